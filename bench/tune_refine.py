"""Choose the refinement's gate on the training panoramas, never on the validation split.

Tilts every panorama of ``--split`` (default: train) to ``--poses`` Fibonacci poses (the same
``poses.dealt_poses`` as eval-upright, another seed), runs the shipped VectorUp with the 8-view
augmentation, detects the line segments once per sample, then refines with every gate of
``--gates`` (the search radius around the CNN's vector, degrees). Prints, per gate, the share
under 5 degrees, the share made worse by more than 2 degrees than the CNN, and the share
refined. The README says how this table and the validation split set the default gate.
``--synthetic N`` uses N synthetic rooms that the upright model never saw (seeds from
2,000,000; its training scenes start at 1,000,000, eval-depth's at 4,000,000) instead, one
pose each with pitch in [-90, 90] and roll in [-180, 180] as in eval-depth.

    python bench/tune_refine.py --images ../shared/data/panoramas --poses 20
    python bench/tune_refine.py --synthetic 100
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from service import poses, rotation
from service.eval_upright import image_paths
from service.refine import detect_segments, refine_upright
from service.synthetic import generate
from service.upright import DEFAULT_MODELS_DIR, UprightEstimator


def tilted_samples(args: argparse.Namespace) -> Iterator[tuple[np.ndarray, str, np.ndarray]]:
    """(true up vector, kind, tilted panorama) for every sample of the run."""
    if args.synthetic:
        rng = np.random.default_rng(args.seed)
        for i in range(args.synthetic):
            room = generate(2_000_000 + i, height=512, kind="indoor").rgb
            v = rotation.pitch_roll_to_vector(rng.uniform(-90, 90), rng.uniform(-180, 180))
            yield v, "indoor", poses.tilt(room, v)
        return
    if not args.images:
        raise SystemExit("--images or --synthetic is needed")
    paths = image_paths(Path(args.images), args.split)
    lattice = poses.dealt_poses(args.poses, len(paths), args.seed)
    for i, (path, kind) in enumerate(paths):
        upright = poses.load_rgb_panorama(path)
        for k in range(args.poses):
            yield lattice[i, k], kind, poses.tilt(upright, lattice[i, k])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", help="real panoramas folder (SOURCES.tsv)")
    parser.add_argument("--synthetic", type=int, default=0, help="held-out rooms instead")
    parser.add_argument("--split", choices=["train", "validation"], default="train")
    parser.add_argument("--poses", type=int, default=20, help="poses per panorama")
    parser.add_argument("--gates", type=float, nargs="+", default=[10, 15, 20, 25, 30, 40, 50])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--models", default=str(DEFAULT_MODELS_DIR))
    args = parser.parse_args()

    estimator = UprightEstimator.from_models_dir(Path(args.models), "upright")
    samples = []  # (truth, kind, CNN vector, segments); the image is only needed for them
    for truth, kind, tilted in tilted_samples(args):  # one full-size image at a time
        v0 = estimator.estimate(tilted).vector
        samples.append((truth, kind, v0, detect_segments(tilted)))
    source = f"{args.synthetic} synthetic rooms" if args.synthetic else f"the {args.split} split"
    model_errors = np.array([rotation.angular_error_deg(s[2], s[0]) for s in samples])
    kinds = np.array([s[1] for s in samples])
    print(
        f"{len(samples)} samples of {source}; CNN + TTA alone: "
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
