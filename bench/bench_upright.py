"""Upright model latency on this CPU: one forward pass, and the TTA estimates.

    python bench/bench_upright.py [--repeats 30] [--threads 0]

For the float VectorUp (``upright``), its int8 copy (``upright-int8``, the service's default)
and AnglesUp, each at its manifest's input size. The TTA figure is
``UprightEstimator.estimate`` on an image already at that size: the service's horizon views
(a first single view, then 16 rotated views in one batch, mapped back and combined) and the
exact views (4 column shifts x 2 mirrors in one batch); the resize from a full panorama is
excluded.
"""

from __future__ import annotations

import argparse

import numpy as np
import onnxruntime as ort

from bench.timing import median_ms
from service.inference.upright import UprightEstimator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--threads", type=int, default=0, help="ORT intra-op threads (0: all)")
    args = parser.parse_args()
    for name in ("upright", "upright-int8", "upright-angles"):
        estimator = UprightEstimator.from_models_dir(name=name, threads=args.threads)
        h, w = estimator.input_hw
        image = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
        single = median_ms(lambda e=estimator, i=image: e.predict(i[None]), args.repeats)
        tta = median_ms(lambda e=estimator, i=image: e.estimate(i), args.repeats)
        exact = median_ms(
            lambda e=estimator, i=image: e.estimate(i, exact_views=True), args.repeats
        )
        print(
            f"{estimator.manifest.name}: {w}x{h} forward {single:6.1f} ms, "
            f"TTA horizon views {tta:6.1f} ms, exact views {exact:6.1f} ms "
            f"(medians of {args.repeats})"
        )
    print(f"onnxruntime {ort.__version__}, threads {args.threads or 'default'}")


if __name__ == "__main__":
    main()
