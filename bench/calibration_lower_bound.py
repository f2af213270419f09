"""Whether publishing a lower bound of each confidence block's share keeps the answers at
the published threshold 99% under 5 degrees per source type, on training-side data.

``calibrate-confidence``'s own samples (``training.calibrate.selection_samples``: the
selection fold and the training ``camera/`` photos, 40 poses each, and 200 unseen synthetic
scenes) go through the service's estimate, calibration off, under ``--orientation``. The
answers are split into 5 folds by panorama; each fold's answers are given the tables fitted
on the other four, per kind of answer, by the shipped rule (``calibration.isotonic``, each
value the share of at least 20 answers) and by a lower-bound rule: the same blocks, equal
adjacent shares pooled, each value the Wilson lower bound of its share at ``z`` (of at
least 20 answers), made non-decreasing. It prints, per rule and per source type (and
outdoors), the share under 5 degrees at the threshold and the share reaching it.

    python -m bench.calibration_lower_bound --data D [--orientation upright] [--z 0.5 1.0 1.645]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from service.geometry import sphere
from service.inference.calibration import MIN_BLOCK_ANSWERS, PUBLISHED_THRESHOLD, isotonic
from service.inference.manifest import DEFAULT_MODELS_DIR
from service.pipeline.engine import Engine, UprightOptions
from training.calibrate import selection_samples

FOLDS = 5
Rule = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def blocks(scores: np.ndarray, right: np.ndarray) -> list[tuple[float, float, float]]:
    """The shipped fit's blocks as (right answers, answers, mean score), bottom up: each
    knot of ``isotonic`` with the answers nearest to it."""
    knots, _ = isotonic(scores, right, MIN_BLOCK_ANSWERS)
    nearest = np.abs(scores[:, None] - knots[None, :]).argmin(1)
    return [(right[nearest == b].sum(), (nearest == b).sum(), k) for b, k in enumerate(knots)]


def wilson_lower(k: float, n: float, z: float) -> float:
    p = k / n
    spread = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (p + z * z / (2 * n) - spread) / (1 + z * z / n)


def lower_bound_rule(z: float) -> Rule:
    def fit(scores: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pooled: list[list] = []  # [right, answers, knots]
        for k, n, knot in blocks(scores, right):
            if pooled and n and pooled[-1][1] and np.isclose(pooled[-1][0] / pooled[-1][1], k / n):
                pooled[-1][0] += k
                pooled[-1][1] += n
                pooled[-1][2].append(knot)
            else:
                pooled.append([k, n, [knot]])
        knots, values, best = [], [], 0.0
        for k, n, ks in pooled:
            best = max(best, wilson_lower(k, max(n, MIN_BLOCK_ANSWERS), z) if n else 0.0)
            knots += ks
            values += [best] * len(ks)
        return np.array(knots), np.array(values)

    return fit


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", nargs="+", required=True)
    parser.add_argument("--orientation", choices=["any", "upright"], default="upright")
    parser.add_argument("--z", type=float, nargs="+", default=[0.5, 1.0, 1.645])
    args = parser.parse_args()
    samples = selection_samples(
        argparse.Namespace(
            data=args.data, poses=40, condition_share=0.5, synthetic=200, seed=31, tilts=None,
            orientation=args.orientation,
        )
    )  # fmt: skip
    engine = Engine.load(DEFAULT_MODELS_DIR, with_depth=False)
    engine.calibration = None
    real = len(samples.panoramas) * samples.poses
    rows = []  # (kind, raw score, error, source type, outdoor, panorama)
    for n, (image, v, _, source) in enumerate(tqdm(samples, desc="answers", mininterval=10)):
        result = engine.estimate_upright(image, UprightOptions(orientation=args.orientation))
        panorama = n // samples.poses if n < real else n
        outdoor = n < real and samples.panoramas[panorama].kind == "outdoor"
        error = sphere.angular_error_deg(result.vector, v)
        rows.append((result.kind, result.confidence or 0.0, error, source, outdoor, panorama))
    engine.close()
    kind, score, error, source, outdoor, panorama = (np.array(c) for c in zip(*rows, strict=True))
    score, right = score.astype(float), error.astype(float) < 5
    fold = (panorama.astype(int) * 7919 + 13) % FOLDS
    shipped: Rule = lambda s, y: isotonic(s, y, MIN_BLOCK_ANSWERS)  # noqa: E731
    rules = [("shipped", shipped)] + [(f"lower bound z={z}", lower_bound_rule(z)) for z in args.z]
    for name, rule in rules:
        confidence = np.zeros(len(score))
        for f in range(FOLDS):
            for k in set(kind.tolist()):
                fit, test = (fold != f) & (kind == k), (fold == f) & (kind == k)
                if fit.any() and test.any():
                    confidence[test] = np.interp(score[test], *rule(score[fit], right[fit]))
        print(name)
        for label, where in [
            *((s, source == s) for s in ("camera", "hdri", "render")),
            ("camera outdoor", (source == "camera") & outdoor),
            ("hdri outdoor", (source == "hdri") & outdoor),
            ("all", np.ones(len(score), bool)),
        ]:
            top = where & (confidence >= PUBLISHED_THRESHOLD)
            share = f"{np.mean(right[top]):.2%}" if top.any() else "-"
            print(
                f"  {label}: {where.sum()} answers; at {PUBLISHED_THRESHOLD}: {share} under 5 "
                f"({np.sum(top & ~right)} not), reached by {top.sum() / where.sum():.1%}"
            )
        for k in sorted(set(kind.tolist())):
            top = (kind == k) & (confidence >= PUBLISHED_THRESHOLD)
            print(
                f"  {k}: {np.sum(kind == k)} answers, {top.sum()} at the threshold, "
                f"{np.sum(top & ~right)} not under 5"
            )


if __name__ == "__main__":
    main()
