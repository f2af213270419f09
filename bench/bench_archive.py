"""Archive throughput per core: the local engine against Ray at 1 and 2 workers, on the same
generated panoramas.

The local engine runs pinned to one core (``sched_setaffinity``), so its images per second
are per core; Ray runs on a local cluster of 1 and then 2 CPUs, one actor per CPU, and its
throughput is divided by the CPUs. Each run starts from an empty output folder; its time
includes loading the models (and, for Ray, starting the cluster), as a real job's does.

    python -m bench.bench_archive [--count 200] [--height 256]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from service.geometry import resample, sphere
from service.io import codecs
from service.synthetic import generate


def make_archive(folder: Path, count: int, height: int) -> None:
    rng = np.random.default_rng(11)
    for k in range(count):
        scene = generate(9000 + k, height=height, kind="indoor" if k % 4 else "outdoor").rgb
        v = sphere.pitch_roll_to_vector(*rng.uniform(-45, 45, 2))
        tilted = resample.rotate(scene, sphere.align_rotation(v).T)
        codecs.write_image(folder / f"p{k:04d}.jpg", tilted)


def timed_batch(src: Path, dst: Path, extra: list[str], cpus: set[int] | None) -> float:
    """Seconds of one ``upright360 batch`` run in a child process (pinned to ``cpus``)."""
    command = [sys.executable, "-m", "service.cli.main", "batch", str(src), str(dst), *extra]
    start = time.perf_counter()
    subprocess.run(
        command,
        check=True,
        stdout=subprocess.DEVNULL,
        preexec_fn=(lambda: os.sched_setaffinity(0, cpus)) if cpus else None,
    )
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=200)
    parser.add_argument("--height", type=int, default=256, help="panorama rows (W = 2H)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "in"
        src.mkdir()
        make_archive(src, args.count, args.height)
        one_core = {sorted(os.sched_getaffinity(0))[0]}
        local = args.count / timed_batch(src, Path(tmp) / "local", [], one_core)
        print(f"{args.count} panoramas {2 * args.height}x{args.height}")
        print(f"local engine, 1 core:  {local:.2f} images/s per core")
        for workers in (1, 2):
            seconds = timed_batch(
                src,
                Path(tmp) / f"ray{workers}",
                ["--engine", "ray", "--workers", str(workers)],
                None,
            )
            per_core = args.count / seconds / workers
            print(
                f"ray, {workers} worker(s):   {args.count / seconds:.2f} images/s, "
                f"{per_core:.2f} per core ({100 * per_core / local:.0f}% of the local engine's)"
            )


if __name__ == "__main__":
    main()
