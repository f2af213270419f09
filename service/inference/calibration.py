"""Calibrated confidence: the raw agreement scores mapped to the chance of being under 5 degrees.

``models/confidence.json`` holds, for each kind of answer (``pipeline.upright.answer_kind``:
``refined``, the lines found the vertical; ``line_free``, the CNN's horizon views answered,
sharpened by a weak vertical or horizon lines or not; ``disputed``, AxisUp and the views chose
other axes), a monotone table of (raw score, share of answers under 5 degrees) fitted by
isotonic regression on training-split poses and synthetic scenes (``upright360
calibrate-confidence``).
``confidence`` in the API is that share: an answer with confidence 0.95 was under 5 degrees
in about 95% of such cases.

The top-level tables are those of the ``any`` orientation prior (fitted on poses over the
whole sphere); a section named after another prior (``upright``) holds that prior's own
tables, fitted on the poses it is for (level and handheld), and a prior without a section
uses the top-level ones.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

KINDS = ("refined", "line_free", "disputed")  # pipeline.upright.answer_kind
PRIOR_SECTIONS = ("upright",)  # orientation priors that may have tables of their own
DEFAULT_CALIBRATION = "confidence.json"
MIN_BLOCK_ANSWERS = 20  # answers behind each value of a table (chosen on training-side data)
PUBLISHED_THRESHOLD = 0.95  # the confidence from which answers are published as 99% under 5 deg


def isotonic(
    scores: np.ndarray, outcomes: np.ndarray, min_count: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """The non-decreasing fit of ``outcomes`` (0/1) against ``scores`` (pool adjacent
    violators): (knot scores, fitted values), one knot per pooled block, at its mean score.
    A block of fewer than ``min_count`` answers is then pooled with the block below it (the
    lowest with the one above), from the top down, so that no value is the share of a
    handful: a few right answers at the top would otherwise be given 1.0. Fewer than
    ``min_count`` answers in all give one value, their right answers' share of ``min_count``
    (the missing ones counted wrong): a lower bound where there is too little to tell."""
    order = np.argsort(scores, kind="stable")
    x, y = np.asarray(scores, float)[order], np.asarray(outcomes, float)[order]
    blocks: list[list[float]] = []  # [sum of y, count, sum of x]
    for xi, yi in zip(x, y, strict=True):
        blocks.append([yi, 1.0, xi])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] > blocks[-1][0] / blocks[-1][1]:
            total, count, xs = blocks.pop()
            blocks[-1] = [blocks[-1][0] + total, blocks[-1][1] + count, blocks[-1][2] + xs]
    i = len(blocks) - 1
    while i >= 0 and len(blocks) > 1:
        if blocks[i][1] >= min_count:
            i -= 1
            continue
        low = max(i - 1, 0)  # blocks[i] pooled with the one below (the lowest with the one above)
        blocks[low] = [a + b for a, b in zip(blocks[low], blocks[low + 1], strict=True)]
        del blocks[low + 1]
        i = low
    knots = np.array([b[2] / b[1] for b in blocks])
    values = np.array([b[0] / max(b[1], min_count) for b in blocks])  # only a lone block is short
    return knots, values


Tables = dict[str, tuple[np.ndarray, np.ndarray]]


def read_tables(data: dict) -> Tables:
    """The ``KINDS`` tables of one section of a calibration file."""
    return {
        kind: (np.array(data[kind]["scores"], float), np.array(data[kind]["values"], float))
        for kind in KINDS
    }


@dataclass(frozen=True)
class ConfidenceCalibration:
    """Per kind of answer, knots (raw scores) and the calibrated values at them; ``priors``:
    the tables of orientation priors that have their own (``tables`` serve the others)."""

    tables: Tables
    priors: dict[str, Tables] = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | Path) -> ConfidenceCalibration:
        """Read a calibration file; ``ValueError`` naming it when missing or invalid."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
            tables = read_tables(data)
            priors = {name: read_tables(data[name]) for name in PRIOR_SECTIONS if name in data}
        except (OSError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"confidence calibration {path} is missing or invalid: {exc}") from exc
        return cls(tables, priors)

    @classmethod
    def beside_models(cls, models_dir: str | Path) -> ConfidenceCalibration | None:
        """The calibration file ``DEFAULT_CALIBRATION`` in ``models_dir``, or None without
        one (the raw scores are then the confidence)."""
        table = Path(models_dir) / DEFAULT_CALIBRATION
        return cls.load(table) if table.is_file() else None

    def apply(self, kind: str, score: float | None, orientation: str = "any") -> float | None:
        """The calibrated confidence of a raw ``score`` of an answer of ``kind`` under the
        ``orientation`` prior."""
        if score is None:
            return None
        return float(np.interp(score, *self.table(kind, orientation)))

    def table(self, kind: str, orientation: str = "any") -> tuple[np.ndarray, np.ndarray]:
        """The (knots, values) table of answers of ``kind`` under the ``orientation`` prior:
        its own section's where it has one, else the top level's."""
        return self.priors.get(orientation, self.tables)[kind]
