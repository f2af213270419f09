"""Confidence calibration: the isotonic fit and its table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from service.evaluation.datasets import RealPanorama
from service.geometry import sphere
from service.inference.calibration import KINDS, ConfidenceCalibration, isotonic
from service.io import codecs
from service.synthetic import generate
from training.upright_data import SelectionSamples


def test_isotonic_pools_violators_into_their_mean():
    knots, values = isotonic(np.array([0.1, 0.2, 0.3, 0.4]), np.array([0, 1, 0, 1]))
    np.testing.assert_allclose(values, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(knots, [0.1, 0.25, 0.4])
    assert np.all(np.diff(values) >= 0)


def test_a_few_right_answers_at_the_top_are_pooled_with_those_below_them():
    """Forty answers right half the time, then three right ones: alone the three would be
    given 1.0; with at least ten answers behind each value the top one is pooled below 1."""
    rng = np.random.default_rng(5)
    scores = np.concatenate([np.linspace(0.0, 0.8, 40), [0.9, 0.95, 0.99]])
    outcomes = np.concatenate([rng.permutation(np.arange(40) % 2), [1, 1, 1]])
    _, alone = isotonic(scores, outcomes)
    knots, values = isotonic(scores, outcomes, min_count=10)
    assert alone[-1] == 1.0 and values[-1] < 0.9
    assert np.all(np.diff(values) >= 0) and np.all(np.diff(knots) > 0)
    assert len(knots) <= scores.size // 10 < len(alone)
    whole = isotonic(scores, outcomes, min_count=scores.size)
    np.testing.assert_allclose(whole[1], [outcomes.mean()])


def test_too_few_answers_give_a_lower_bound_not_their_share():
    """Nine answers, all right, fitted with at least twenty behind each value: one value,
    nine twentieths (the eleven missing counted wrong), not 1.0."""
    knots, values = isotonic(np.linspace(0.5, 0.9, 9), np.ones(9), min_count=20)
    assert len(knots) == 1 and values[0] == pytest.approx(9 / 20)
    _, enough = isotonic(np.linspace(0.5, 0.9, 30), np.ones(30), min_count=20)
    np.testing.assert_allclose(enough, [1.0])  # thirty of thirty are their own share


def test_a_calibrated_score_is_the_observed_frequency(tmp_path):
    rng = np.random.default_rng(3)
    scores = rng.uniform(0, 1, 20_000)
    truth = scores**2  # the raw score over-states the chance of being right
    outcomes = rng.uniform(0, 1, scores.size) < truth
    knots, values = isotonic(scores, outcomes)
    table = {kind: {"scores": knots.tolist(), "values": values.tolist()} for kind in KINDS}
    (tmp_path / "confidence.json").write_text(json.dumps(table))
    calibration = ConfidenceCalibration.load(tmp_path / "confidence.json")
    for score in (0.3, 0.6, 0.9):
        assert calibration.apply("refined", score) == pytest.approx(score**2, abs=0.05)
    assert calibration.apply("line_free", None) is None
    with pytest.raises(ValueError, match="invalid"):
        ConfidenceCalibration.load(tmp_path / "missing.json")


def test_a_prior_with_its_own_tables_uses_them_and_the_others_the_top_level_ones(tmp_path):
    def table(value: float) -> dict:
        return {"scores": [0.0, 1.0], "values": [value, value]}

    data = {"refined": table(0.3), "line_free": table(0.4), "disputed": table(0.1)}
    data["upright"] = {"refined": table(0.8), "line_free": table(0.9), "disputed": table(0.2)}
    (tmp_path / "confidence.json").write_text(json.dumps(data))
    calibration = ConfidenceCalibration.load(tmp_path / "confidence.json")
    assert calibration.apply("refined", 0.5, "upright") == pytest.approx(0.8)
    assert calibration.apply("line_free", 0.5, "upright") == pytest.approx(0.9)
    assert calibration.apply("refined", 0.5, "any") == pytest.approx(0.3)
    assert calibration.apply("line_free", 0.5) == pytest.approx(0.4)
    assert calibration.apply("disputed", 0.5, "upright") == pytest.approx(0.2)
    del data["upright"]["line_free"]
    (tmp_path / "confidence.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="invalid"):
        ConfidenceCalibration.load(tmp_path / "confidence.json")


def test_selection_samples_follow_their_protocols_in_turn(tmp_path):
    """Calibration samples under ``level`` and ``handheld`` in turn: level views are the
    panorama as it is (up +z), handheld ones are tilted by 3-30 degrees; the synthetic
    scenes after them alternate the same way."""
    path = tmp_path / "room.png"
    room = generate(3, height=64, kind="indoor").rgb
    codecs.write_image(path, room)
    panorama = RealPanorama(path, "repo", "indoor", "MIT", "group")
    samples = SelectionSamples([panorama], 4, 0.0, 2, 7_000_000, 1, ("level", "handheld"))
    got = list(samples)
    assert len(got) == len(samples) == 6
    tilts = [sphere.tilt_deg(v) for _, v, _, _ in got]
    assert [source for *_, source in got] == ["camera"] * 4 + ["render"] * 2
    assert tilts[0] == tilts[2] == tilts[4] == 0.0
    assert all(3.0 <= tilts[k] <= 30.0 for k in (1, 3, 5))
    level_image = got[0][0]
    assert level_image.shape == room.shape
    assert sorted(map(tuple, level_image[10])) == sorted(map(tuple, room[10]))  # turned only
