"""Choose AxisUp's test-time views and the flag's threshold on training-side data only.

Runs the service's whole upright estimate on tilted poses of the training split's selection
fold (``datasets.selection_fold``; a share under a random capture condition) and on synthetic
scenes the models never saw (seeds from 8,000,000), once per number of AxisUp views in
``--views``. Prints per setting: the share under 5 and 12 degrees, the inverted answers with
and without the flag at each threshold of ``--thresholds``, the flagged share, and the time
per estimate. The validation split is never read.

    python -m bench.tune_axis --data ../shared/data/panoramas ../shared/data/hdri --poses 12
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from service.geometry import sphere
from service.inference.axis import DEFAULT_AXIS_MODEL, AxisViews
from service.inference.manifest import DEFAULT_MODELS_DIR
from service.pipeline.engine import Engine, ModelNames
from service.pipeline.upright import estimate_upright
from training.upright_data import SelectionSamples

SCENES = 8_000_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", nargs="+", required=True)
    parser.add_argument("--poses", type=int, default=12, help="per selection-fold panorama")
    parser.add_argument("--condition-share", type=float, default=0.5)
    parser.add_argument("--synthetic", type=int, default=60)
    parser.add_argument(
        "--views",
        type=AxisViews.parse,
        nargs="+",
        default=[AxisViews.parse(text) for text in ("1", "2", "4", "8", "8:1:0.98")],
        help="count or count:first:sure (AxisViews)",
    )
    parser.add_argument("--thresholds", type=float, nargs="+", default=[0.6, 0.8, 0.9, 0.95])
    parser.add_argument("--models", default=str(DEFAULT_MODELS_DIR))
    parser.add_argument("--axis-model", default=DEFAULT_AXIS_MODEL, help="AxisUp manifest name")
    parser.add_argument("--seed", type=int, default=53)
    args = parser.parse_args()
    engine = Engine.load(args.models, ModelNames(axis=args.axis_model), with_depth=False)
    model = engine.upright["vectorup"]
    data = list(
        SelectionSamples.from_data(
            args.data, args.poses, args.condition_share, args.synthetic, SCENES, args.seed
        )
    )
    print(f"{len(data)} samples (selection fold and {args.synthetic} synthetic scenes)")
    for views in args.views:
        errors, probabilities, flags, times = [], [], [], []
        for image, v, _ in data:
            start = time.perf_counter()
            result = estimate_upright(image, model, engine.axis, axis_views=views)
            times.append((time.perf_counter() - start) * 1000)
            errors.append(sphere.angular_error_deg(result.vector, v))
            probabilities.append(result.axis.probability)
            flags.append(result.flipped_suspect)
        errors, probabilities = np.array(errors), np.array(probabilities)
        inverted = errors > 90
        by_threshold = ", ".join(
            f"p<{t}: {np.sum(inverted & (probabilities >= t))} unflagged / "
            f"{np.mean(probabilities < t):.1%} flagged"
            for t in args.thresholds
        )
        print(
            f"views {views.count}:{views.first}:{views.sure}: {np.mean(errors < 5):.1%} <5, "
            f"{np.mean(errors < 12):.1%} <12, "
            f"inverted {inverted.sum()}; {by_threshold}; median {np.median(times):.0f} ms"
        )
    engine.close()


if __name__ == "__main__":
    main()
