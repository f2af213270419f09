"""The confidence tables' least block (``calibration.MIN_BLOCK_ANSWERS``), chosen on the
training split: each candidate is fitted as ``upright360 calibrate-confidence`` fits it, on
that command's samples of the selection fold (its defaults), and scored on the fit fold's
(``--poses`` per panorama of the prior's protocols, half under a capture condition, no
synthetic scene; the models were trained on this fold, its figures are in-sample for
them). The validation split is not read. Per prior and kind of answer it prints the fit
fold's Brier score (mean squared gap between the confidence and being under 5 degrees) and
how many answers got 0.95 or more, and how many of them were under 5 degrees. ``--tables``
scores confidence files too (an earlier release's, say).

    python -m bench.calibration_blocks --data ../shared/data/panoramas ../shared/data/hdri
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from service.cli.main import build_parser
from service.evaluation import datasets
from service.inference.calibration import KINDS, ConfidenceCalibration, isotonic
from service.pipeline.engine import Engine
from training.calibrate import DEFAULT_TILTS, answers, selection_samples

CANDIDATES = (1, 10, 20, 30, 50)
PUBLISHED = 0.95  # the README's confidence threshold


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
    args = parser.parse_args()
    files = {path: ConfidenceCalibration.load(path) for path in args.tables}  # read first
    engine = Engine.load(with_depth=False)
    fit = datasets.training_folds(*args.data)["fit"]
    for orientation in DEFAULT_TILTS:
        command = ["calibrate-confidence", "--data", *args.data, "--orientation", orientation]
        samples = selection_samples(build_parser().parse_args(command))
        fitted = answers(engine, samples, orientation)
        # the fit fold's own poses: other panoramas, and a seed of their own
        fit_poses = replace(
            samples, panoramas=fit, poses=args.poses, synthetic=0, seed=samples.seed + 1
        )
        scored = answers(engine, fit_poses, orientation)
        for kind in KINDS:
            scores, errors, _ = scored[kind]
            right = errors < 5.0
            print(
                f"{orientation}, {kind}: {right.size} fit-fold answers, "
                f"{right.mean():.1%} under 5 deg; fitted on {fitted[kind][0].size}"
            )
            for count in CANDIDATES:
                table = isotonic(fitted[kind][0], fitted[kind][1] < 5.0, count)
                knots = len(table[0])
                print(f"  least block {count}: {knots} knots, {score(table, scores, right)}")
            for path, calibration in files.items():
                print(f"  {path}: {score(calibration.table(kind, orientation), scores, right)}")
    engine.close()


if __name__ == "__main__":
    main()
