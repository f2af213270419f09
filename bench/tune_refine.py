"""Choose the refinement's gate on the training panoramas, never on the validation split.

Tilts every panorama of ``--split`` (default: train) to ``--poses`` Fibonacci poses (the same
``poses.dealt_poses`` as eval-upright, another seed), runs the service's VectorUp (the int8
copy; ``--upright-model upright`` for the float model) with both view sets of its test-time
augmentation, detects the line segments once per sample, then refines with every gate of
``--gates`` (the search radius around the exact views' vector, degrees; the service searches
around its single view first), keeping the horizon views' vector where nothing is refined.
Prints, per gate, the share under 5 degrees, the share made worse by more than 2 degrees than
the CNN (its horizon views), and the share refined. The README says how this table and the
validation split set the default gate.
``--synthetic N`` uses N synthetic rooms that the upright model never saw (seeds from
2,000,000; its training scenes start at 1,000,000, eval-depth's at 4,000,000) instead, one
pose each with pitch in [-90, 90] and roll in [-180, 180] as in eval-depth.

    python bench/tune_refine.py --images ../shared/data/panoramas --poses 20
    python bench/tune_refine.py --synthetic 100

``--far-priors`` tests the service's whole refinement (``pipeline.upright.refine_estimate``:
the gate, the wide search, the room frame and AxisUp's choice of its axis) against priors
further off than the CNN usually is: the true vector turned by a random angle in 30-45
degrees (beyond the gate; the wide search should recover the vertical) and in 50-88 degrees
(a horizontal room axis can then lie near the prior: AxisUp must pick the true axis).

    python bench/tune_refine.py --synthetic 120 --far-priors
    python bench/tune_refine.py --images ../shared/data/panoramas --poses 8 --far-priors
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from service.evaluation import poses
from service.evaluation.upright import image_paths
from service.geometry import sphere
from service.geometry.vanishing import detect_segments, refine_upright
from service.inference.axis import AxisClassifier
from service.inference.manifest import DEFAULT_MODELS_DIR, DEFAULT_UPRIGHT_MODEL
from service.inference.upright import UprightEstimator
from service.pipeline.upright import refine_estimate
from service.synthetic import generate


def tilted_samples(args: argparse.Namespace) -> Iterator[tuple[np.ndarray, str, np.ndarray]]:
    """(true up vector, kind, tilted panorama) for every sample of the run."""
    if args.synthetic:
        rng = np.random.default_rng(args.seed)
        for i in range(args.synthetic):
            room = generate(2_000_000 + i, height=512, kind="indoor").rgb
            v = sphere.pitch_roll_to_vector(rng.uniform(-90, 90), rng.uniform(-180, 180))
            yield v, "indoor", poses.tilt(room, v)
        return
    if not args.images:
        raise SystemExit("--images or --synthetic is needed")
    paths = image_paths([Path(folder) for folder in args.images], args.split)
    lattice = poses.dealt_poses(args.poses, len(paths), args.seed)
    for i, (path, kind) in enumerate(paths):
        upright = poses.load_rgb_panorama(path)
        for k in range(args.poses):
            yield lattice[i, k], kind, poses.tilt(upright, lattice[i, k])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", nargs="*", help="real panorama folders (SOURCES.tsv)")
    parser.add_argument("--synthetic", type=int, default=0, help="held-out rooms instead")
    parser.add_argument("--split", choices=["train", "validation"], default="train")
    parser.add_argument("--poses", type=int, default=20, help="poses per panorama")
    parser.add_argument("--gates", type=float, nargs="+", default=[10, 15, 20, 25, 30, 40, 50])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--models", default=str(DEFAULT_MODELS_DIR))
    parser.add_argument("--upright-model", default=DEFAULT_UPRIGHT_MODEL, help="the service's")
    parser.add_argument("--far-priors", action="store_true", help="see the module docstring")
    args = parser.parse_args()

    if args.far_priors:
        far_priors(args, AxisClassifier.from_models_dir(Path(args.models)))
        return
    estimator = UprightEstimator.from_models_dir(Path(args.models), args.upright_model)
    # (truth, kind, exact views' vector: the lines' search centre, horizon views' vector: the
    # answer when they refine nothing, segments); the image is only needed for them
    samples = []
    for truth, kind, tilted in tilted_samples(args):  # one full-size image at a time
        small = estimator.model_input(tilted)
        prior = estimator.estimate(small, exact_views=True).vector
        samples.append(
            (truth, kind, prior, estimator.estimate(small).vector, detect_segments(tilted))
        )
    source = f"{args.synthetic} synthetic rooms" if args.synthetic else f"the {args.split} split"
    truths = [s[0] for s in samples]
    model_errors = np.array([sphere.angular_error_deg(s[3], s[0]) for s in samples])
    prior_errors = np.array([sphere.angular_error_deg(s[2], s[0]) for s in samples])
    kinds = np.array([s[1] for s in samples])
    print(
        f"{len(samples)} samples of {source}; CNN + TTA alone: "
        f"{np.mean(model_errors < 5):.1%} under 5 deg, median {np.median(model_errors):.2f} "
        f"(exact views: {np.mean(prior_errors < 5):.1%}, {np.median(prior_errors):.2f})"
    )
    print(f"{'gate':>6} {'<5':>7} {'indoor<5':>9} {'outdoor<5':>10} {'worse>2':>8} {'refined':>8}")
    for gate in args.gates:
        results = [
            refine_upright(None, prior, max_deviation_deg=gate, segments=segments)
            for _, _, prior, _, segments in samples
        ]
        answers = [r.vector if r.refined else s[3] for r, s in zip(results, samples, strict=True)]
        errors = np.array(
            [sphere.angular_error_deg(a, t) for a, t in zip(answers, truths, strict=True)]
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


FAR_PRIOR_RANGES_DEG = ((30.0, 45.0), (50.0, 88.0))


def turned(v: np.ndarray, angle_deg: float, rng: np.random.Generator) -> np.ndarray:
    """``v`` turned by ``angle_deg`` about a random axis perpendicular to it."""
    axis = np.cross(v, rng.normal(size=3))
    return sphere.axis_angle_matrix(axis / np.linalg.norm(axis), np.radians(angle_deg)) @ v


def far_priors(args: argparse.Namespace, axis: AxisClassifier) -> None:
    """Per prior range: share under 5 degrees (with ``refine_upright``'s gate alone too), share
    worse than the prior by 2 degrees, share refined."""
    rng = np.random.default_rng(args.seed + 1)
    rows = {bounds: [] for bounds in FAR_PRIOR_RANGES_DEG}  # (kind, off, error, refined, gated)
    for truth, kind, tilted in tilted_samples(args):
        segments = detect_segments(tilted)
        for low, high in FAR_PRIOR_RANGES_DEG:
            off = rng.uniform(low, high)
            prior = turned(truth, off, rng)
            result, _ = refine_estimate(prior, segments, axis, axis.model_input(tilted))
            gated = refine_upright(None, prior, segments=segments).vector
            error = sphere.angular_error_deg(result.vector, truth)
            gated_error = sphere.angular_error_deg(gated, truth)
            rows[(low, high)].append((kind, off, error, result.refined, gated_error))
    print(
        f"{'prior off':>10} {'n':>5} {'gate<5':>7} {'<5':>7} {'indoor<5':>9} {'worse>2':>8} "
        f"{'refined':>8}"
    )
    for (low, high), found in rows.items():
        kinds = np.array([r[0] for r in found])
        off, errors = np.array([r[1] for r in found]), np.array([r[2] for r in found])
        indoor = f"{np.mean(errors[kinds == 'indoor'] < 5):.1%}" if "indoor" in kinds else "-"
        gated = np.array([r[4] for r in found])
        print(
            f"{f'{low:.0f}-{high:.0f}':>10} {len(found):>5} {np.mean(gated < 5):7.1%} "
            f"{np.mean(errors < 5):7.1%} "
            f"{indoor:>9} {np.mean(errors > off + 2):8.1%} {np.mean([r[3] for r in found]):8.1%}"
        )


if __name__ == "__main__":
    main()
