"""The 360 adapter's own time: cutting the views, aligning them, blending them, the model aside.

A perspective oracle (``tests/oracle_models.py``, affine: the alignment has scales and shifts
to solve and floors to fit) runs on the icosahedron's 20 views (90 degrees, 384 pixels, the
service's defaults) of a 2048 x 1024 depth-coded synthetic room, blended at 2048 x 1024, on
``--threads`` threads (OpenCV's, the cut's and the blend's). Medians over ``--repeats`` runs
after a warm one (the views' maps are made once per size and cached), in ms of wall time and
of CPU time
(every thread's: on a shared machine the wall time also holds other jobs' turns): each step,
their sum (the adapter's own time) and the model's forward for comparison; then the first
call's whole time (the maps made).

    python -m bench.bench_adapter_time [--threads 2] [--repeats 15] [--views 20]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from bench.timing import median_ms
from service.geometry import view_sets
from service.inference.depth import PerspectiveEstimator
from service.inference.manifest import load_manifest
from service.pipeline.panorama_depth import PerspectiveDepth, PerspectiveOptions
from service.pipeline.view_alignment import align_views
from service.synthetic import generate
from tests.oracle_models import encode_depth, oracle_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--views", type=int, default=20, choices=view_sets.VIEW_COUNTS)
    parser.add_argument("--output-height", type=int, default=1024)
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    folder = Path(tempfile.mkdtemp(prefix="upright360-oracle-"))
    manifest = load_manifest(oracle_model(folder, "oracle", "perspective", True))
    options = PerspectiveOptions(args.views, None, 384, args.output_height, args.threads)
    model = PerspectiveDepth(PerspectiveEstimator(manifest, args.threads), options)
    views = model.view_set
    image = encode_depth(generate(4_000_000, 1024, "indoor").depth)
    start = time.perf_counter()
    model.predict_model_size(image)
    first_ms = (time.perf_counter() - start) * 1000.0
    cut, _ = view_sets.cut_views(image, views)
    raw = model.estimator.run(cut, views.fov_deg)
    up = views.directions[..., 2]
    overlaps = view_sets.overlaps(views)
    output = model.estimator.output

    def align() -> object:
        return align_views(
            raw.values, raw.usable, model.factor, up, output.invariance, output.inverse, overlaps
        )

    alignment = align()
    distances = model.estimator.to_depth(raw, alignment.scales, alignment.shifts, model.factor)
    distances = distances.astype(np.float32)
    steps = {
        "cut the views": lambda: view_sets.cut_views(image, views, args.threads),
        "align them": align,
        "to depth": lambda: model.estimator.to_depth(
            raw, alignment.scales, alignment.shifts, model.factor
        ),
        "blend": lambda: view_sets.blend(
            distances, views, model.output_hw, raw.confidence, args.threads
        ),
    }
    times = {name: median_ms(step, args.repeats) for name, step in steps.items()}
    cpu = {name: median_ms(step, args.repeats, time.process_time) for name, step in steps.items()}
    forward = median_ms(lambda: model.estimator.run(cut, views.fov_deg), args.repeats)
    print(
        f"{views.count} views of {views.fov_deg:g} deg, {views.width} px, of a 2048x1024 "
        f"panorama, blended at {model.output_hw[1]}x{model.output_hw[0]}, {args.threads} "
        f"threads, wall (CPU of every thread) ms: "
        + ", ".join(f"{k} {times[k]:.1f} ({cpu[k]:.1f})" for k in times)
    )
    print(
        f"the adapter's own time {sum(times.values()):.1f} ms wall, {sum(cpu.values()):.1f} ms "
        f"CPU (the oracle's forward {forward:.1f} ms); the first call {first_ms:.0f} ms in all "
        "(its maps made once)"
    )


if __name__ == "__main__":
    main()
