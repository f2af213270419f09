"""Depth EXR writing time: ``codecs.encode_depth_exr`` (through a temporary file) against
OpenEXR writing to a Python stream, alone and beside a thread that runs Python code (as the
service's event loop and other requests do), with OpenEXR's pool at 0 threads and at the
service's ``exr_threads``.

The depth is the shipped model's for ``--image`` at 2048x1024 (a blurred noise panorama
without it), rounded to the service's ``exr_mantissa_bits``, at its ``exr_zip_level``; each
figure is the median of ``--repeats`` writes after one warm-up.

    python -m bench.bench_exr --image PANO   # e.g. a ZInD room of ../shared/data/panoramas
"""

from __future__ import annotations

import argparse
import io
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from bench.bench_rotation import panorama
from bench.timing import median_ms
from service.api.settings import Settings
from service.inference.depth import DepthEstimator
from service.io import codecs


def stream_write(depth: np.ndarray, bits: int) -> bytes:
    """What ``encode_depth_exr`` replaced: the same file written to a ``BytesIO``."""
    stream = io.BytesIO()
    codecs.depth_exr_file(depth, bits).write(stream)
    return stream.getvalue()


@contextmanager
def busy_python_thread() -> Iterator[None]:
    """A thread running a pure-Python loop (it takes the GIL whenever it can)."""
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            pass

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", default=None, help="a 2:1 panorama (JPEG/PNG)")
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    settings = Settings()
    depth = DepthEstimator.from_models_dir().predict(panorama(args.image, 1024)).depth
    bits = settings.exr_mantissa_bits
    codecs.set_exr_zip_level(settings.exr_zip_level)
    assert stream_write(depth, bits) == codecs.encode_depth_exr(depth, bits)  # the same bytes
    writers: dict[str, Callable[[], object]] = {
        "encode_depth_exr (temporary file)": lambda: codecs.encode_depth_exr(depth, bits),
        "Python stream": lambda: stream_write(depth, bits),
    }
    for threads in sorted({0, settings.exr_threads}):
        codecs.set_exr_threads(threads)
        for name, write in writers.items():
            alone = median_ms(write, args.repeats)
            with busy_python_thread():
                beside = median_ms(write, args.repeats)
            print(
                f"depth EXR 2048x1024, {bits} bits, zip level {settings.exr_zip_level}, "
                f"{threads} OpenEXR threads, {name}: {alone:.1f} ms alone, "
                f"{beside:.1f} ms beside a busy Python thread ({beside / alone:.2f}x)"
            )


if __name__ == "__main__":
    main()
