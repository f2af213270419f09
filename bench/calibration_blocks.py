"""The confidence tables' least block (``calibration.MIN_BLOCK_ANSWERS``), chosen on the
training split: each candidate is fitted as ``upright360 calibrate-confidence`` fits it, on
the selection fold's samples (``SelectionSamples`` with that command's defaults), and scored
on the fit fold's (``--poses`` per panorama of the prior's protocols, half under a capture
condition, no synthetic scene; the models were trained on this fold, its figures are
in-sample for them). The validation split is not read. Per prior and kind of answer it
prints the fit fold's Brier score (mean squared gap between the confidence and being under
5 degrees) and how many answers got 0.95 or more, and how many of them were under 5 degrees.
``--tables`` scores confidence files too (an earlier release's, say).

    python -m bench.calibration_blocks --data ../shared/data/panoramas ../shared/data/hdri
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from service.evaluation import datasets
from service.geometry import sphere
from service.inference.calibration import KINDS, isotonic
from service.pipeline.engine import Engine, UprightOptions
from training.calibrate import CALIBRATION_SCENES, DEFAULT_TILTS
from training.upright_data import SelectionSamples

CANDIDATES = (1, 10, 20, 30, 50)
PUBLISHED = 0.95  # the README's confidence threshold


def answers(engine: Engine, samples: SelectionSamples, orientation: str) -> dict:
    """Per kind of answer, (raw scores, under 5 degrees) of the service's estimates."""
    rows = {kind: ([], []) for kind in KINDS}
    for image, v, _ in samples:
        result = engine.estimate_upright(image, UprightOptions(orientation=orientation))
        scores, right = rows[result.kind]
        scores.append(result.confidence or 0.0)
        right.append(sphere.angular_error_deg(result.vector, v) < 5.0)
    return {kind: (np.array(s), np.array(r, bool)) for kind, (s, r) in rows.items()}


def score(table: tuple[np.ndarray, np.ndarray], scores: np.ndarray, right: np.ndarray) -> str:
    """The Brier score of a (knots, values) table on answers, and its claims at 0.95."""
    confidence = np.interp(scores, *table)
    sure = confidence >= PUBLISHED
    return (
        f"Brier {np.mean((confidence - right) ** 2):.4f}, {sure.sum()} at {PUBLISHED} or more "
        f"({right[sure].sum()} under 5 deg)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", nargs="+", required=True, help="panorama folders (SOURCES.tsv)")
    parser.add_argument("--poses", type=int, default=4, help="fit-fold poses per panorama")
    parser.add_argument("--tables", nargs="*", default=[], help="confidence files to score too")
    parser.add_argument("--seed", type=int, default=31, help="calibrate-confidence's seed")
    args = parser.parse_args()
    files = {path: json.loads(Path(path).read_text()) for path in args.tables}  # read first
    engine = Engine.load(with_depth=False)
    engine.calibration = None  # the raw scores are what the tables map
    fit = datasets.training_folds(*args.data)["fit"]
    for orientation, tilts in DEFAULT_TILTS.items():
        selection = SelectionSamples.from_data(
            args.data, 40, 0.5, 200, CALIBRATION_SCENES, args.seed, tilts
        )
        fitted = answers(engine, selection, orientation)
        seed = args.seed + 1
        fit_poses = SelectionSamples(fit, args.poses, 0.5, 0, CALIBRATION_SCENES, seed, tilts)
        scored = answers(engine, fit_poses, orientation)
        for kind in KINDS:
            right = scored[kind][1]
            print(
                f"{orientation}, {kind}: {right.size} fit-fold answers, "
                f"{right.mean():.1%} under 5 deg; fitted on {fitted[kind][1].size}"
            )
            for count in CANDIDATES:
                table = isotonic(*fitted[kind], count)
                knots = len(table[0])
                print(f"  least block {count}: {knots} knots, {score(table, *scored[kind])}")
            for path, whole in files.items():
                section = whole if orientation == "any" else whole[orientation]
                table = (np.array(section[kind]["scores"]), np.array(section[kind]["values"]))
                print(f"  {path}: {score(table, *scored[kind])}")
    engine.close()


if __name__ == "__main__":
    main()
