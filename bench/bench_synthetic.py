"""Synthetic panorama generator speed: indoor scenes per second on one core.

Generates ``--count`` indoor panoramas (seeds 0..count-1, after one warm-up scene) at
``--size`` (default 1024x512) with OpenCV and the BLAS limited to one thread, and prints the
rate. Run it as

    OMP_NUM_THREADS=1 python bench/bench_synthetic.py [--count 20] [--size 1024x512]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2

from service.synthetic import generate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--size", default="1024x512", help="WIDTHxHEIGHT, width = 2 * height")
    parser.add_argument("--kind", default="indoor", choices=["indoor", "outdoor", "mixed"])
    args = parser.parse_args()
    cv2.setNumThreads(1)
    width, height = (int(v) for v in args.size.lower().split("x"))
    if width != 2 * height:
        raise SystemExit(f"--size must have width = 2 * height. Got {args.size}.")
    generate(10_000, height, args.kind)  # warm-up
    times = []
    start = time.perf_counter()
    for seed in range(args.count):
        t0 = time.perf_counter()
        generate(seed, height, args.kind)
        times.append(time.perf_counter() - t0)
    total = time.perf_counter() - start
    print(
        f"{args.kind} {width}x{height}, one core (cv2 threads {cv2.getNumThreads()}): "
        f"{args.count} scenes in {total:.2f} s = {args.count / total:.2f} scenes/s "
        f"(median {1000 * statistics.median(times):.0f} ms, max {1000 * max(times):.0f} ms)"
    )


if __name__ == "__main__":
    main()
