"""Choose the refinement's gate on the training panoramas, never on the validation split.

Tilts every panorama of ``--split`` (default: train) to ``--poses`` Fibonacci poses (the same
``poses.dealt_poses`` as eval-upright, another seed), runs the shipped VectorUp with the 8-view
augmentation, detects the line segments once per sample, then refines with every gate of
``--gates`` (the search radius around the CNN's vector, degrees). Prints, per gate, the share
under 5 degrees, the share made worse by more than 2 degrees than the CNN, and the share
refined. The default in ``service.refine`` is the gate chosen from this table.

    python bench/tune_refine.py --images ../shared/data/panoramas --poses 20
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from service import poses, rotation
from service.eval_upright import image_paths
from service.progress import progress
from service.refine import detect_segments, refine_upright
from service.upright import DEFAULT_MODELS_DIR, UprightEstimator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", required=True, help="real panoramas folder (SOURCES.tsv)")
    parser.add_argument("--split", choices=["train", "validation"], default="train")
    parser.add_argument("--poses", type=int, default=20, help="poses per panorama")
    parser.add_argument("--gates", type=float, nargs="+", default=[10, 15, 20, 25, 30])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--models", default=str(DEFAULT_MODELS_DIR))
    args = parser.parse_args()

    paths = image_paths(Path(args.images), args.split)
    estimator = UprightEstimator.from_models_dir(Path(args.models), "upright")
    lattice = poses.dealt_poses(args.poses, len(paths), args.seed)
    samples = []  # (truth, kind, CNN vector, segments); the image is only needed for them
    jobs = [(i, k) for i in range(len(paths)) for k in range(args.poses)]
    upright = None
    for i, k in progress(jobs, label="samples"):
        if k == 0:
            upright = poses.load_rgb_panorama(paths[i][0])
        tilted = poses.tilt(upright, lattice[i, k])
        v0 = estimator.estimate(tilted).vector
        samples.append((lattice[i, k], paths[i][1], v0, detect_segments(tilted)))

    model_errors = np.array([rotation.angular_error_deg(s[2], s[0]) for s in samples])
    kinds = np.array([s[1] for s in samples])
    print(
        f"{len(samples)} samples of the {args.split} split; CNN + TTA alone: "
        f"{np.mean(model_errors < 5):.1%} under 5 deg, median {np.median(model_errors):.2f}"
    )
    print(f"{'gate':>6} {'<5':>7} {'indoor<5':>9} {'outdoor<5':>10} {'worse>2':>8} {'refined':>8}")
    for gate in args.gates:
        results = [
            refine_upright(None, v0, max_deviation_deg=gate, segments=segments)
            for _, _, v0, segments in samples
        ]
        truths = [s[0] for s in samples]
        errors = np.array(
            [rotation.angular_error_deg(r.vector, t) for r, t in zip(results, truths, strict=True)]
        )
        by_kind = {
            kind: f"{np.mean(errors[kinds == kind] < 5):.1%}" if np.any(kinds == kind) else "-"
            for kind in ("indoor", "outdoor")
        }
        print(
            f"{gate:6.1f} {np.mean(errors < 5):7.1%} {by_kind['indoor']:>9} "
            f"{by_kind['outdoor']:>10} {np.mean(errors > model_errors + 2):8.1%} "
            f"{np.mean([r.refined for r in results]):8.1%}"
        )


if __name__ == "__main__":
    main()
