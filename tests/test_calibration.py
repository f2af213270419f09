"""Confidence calibration: the isotonic fit and its table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from service.inference.calibration import ConfidenceCalibration, isotonic


def test_isotonic_pools_violators_into_their_mean():
    knots, values = isotonic(np.array([0.1, 0.2, 0.3, 0.4]), np.array([0, 1, 0, 1]))
    np.testing.assert_allclose(values, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(knots, [0.1, 0.25, 0.4])
    assert np.all(np.diff(values) >= 0)


def test_a_calibrated_score_is_the_observed_frequency(tmp_path):
    rng = np.random.default_rng(3)
    scores = rng.uniform(0, 1, 20_000)
    truth = scores**2  # the raw score over-states the chance of being right
    outcomes = rng.uniform(0, 1, scores.size) < truth
    knots, values = isotonic(scores, outcomes)
    table = {
        kind: {"scores": knots.tolist(), "values": values.tolist()}
        for kind in ("refined", "line_free")
    }
    (tmp_path / "confidence.json").write_text(json.dumps(table))
    calibration = ConfidenceCalibration.load(tmp_path / "confidence.json")
    for score in (0.3, 0.6, 0.9):
        assert calibration.apply("refined", score) == pytest.approx(score**2, abs=0.05)
    assert calibration.apply("line_free", None) is None
    with pytest.raises(ValueError, match="invalid"):
        ConfidenceCalibration.load(tmp_path / "missing.json")
