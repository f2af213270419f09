"""Does /upright's smaller JPEG decode change its answers? A paired check on training data.

/upright decodes a large JPEG at 1/2, 1/4 or 1/8 of its size (``decode_panorama``'s
``min_rows``: the rows the estimate reads). This tilts every training-split panorama with at
least ``--min-rows`` rows to ``--poses`` poses at its own size, encodes each as a JPEG of
``--quality``, decodes it both ways and runs the service's whole upright estimate on each.
Prints, per decode, the share under 5 and 12 degrees, the inverted answers (those without
the flag) and the median time of decode + estimate; then the angle between the two answers
of each pose (median, 99th percentile, largest). The validation split is never read.

    python -m bench.jpeg_decode --data ../shared/data/panoramas ../shared/data/hdri
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from service.evaluation import datasets, poses
from service.geometry import sphere
from service.io import codecs
from service.io.decode import DecodeLimits, decode_panorama
from service.pipeline.engine import Engine

SEED = 61  # a lattice of its own


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", nargs="+", required=True)
    parser.add_argument("--poses", type=int, default=8, help="per panorama")
    parser.add_argument("--min-rows", type=int, default=1024, help="panoramas at least this tall")
    parser.add_argument("--quality", type=int, default=90)
    args = parser.parse_args()
    train, _ = datasets.split_real(datasets.real_panoramas(*args.data))
    images = [poses.load_rgb_panorama(p.path) for p in train]
    images = [image for image in images if image.shape[0] >= args.min_rows]
    engine = Engine.load(with_depth=False)
    rows = engine.upright_rows()
    lattice = poses.dealt_poses(args.poses, len(images), SEED)
    answers = {"full": [], "reduced": []}
    errors = {"full": [], "reduced": []}
    flags = {"full": [], "reduced": []}
    times = {"full": [], "reduced": []}
    for image, vectors in zip(images, lattice, strict=True):
        for v in vectors:
            data = codecs.encode_image(poses.tilt(image, v), ".jpg", args.quality)
            for name, min_rows in (("full", None), ("reduced", rows)):
                start = time.perf_counter()
                decoded = decode_panorama(data, DecodeLimits(), min_rows)
                result = engine.estimate_upright(decoded.image)
                times[name].append((time.perf_counter() - start) * 1000)
                answers[name].append(result.vector)
                errors[name].append(sphere.angular_error_deg(result.vector, v))
                flags[name].append(result.flipped_suspect)
    count = len(errors["full"])
    print(f"{count} poses of {len(images)} training panoramas of >= {args.min_rows} rows")
    for name in answers:
        e, f = np.array(errors[name]), np.array(flags[name])
        print(
            f"{name} decode: {np.mean(e < 5):.1%} <5, {np.mean(e < 12):.1%} <12, inverted "
            f"{np.sum(e > 90)} ({np.sum((e > 90) & ~f)} without the flag); decode + estimate "
            f"median {np.median(times[name]):.0f} ms"
        )
    between = sphere.angular_error_deg(np.array(answers["full"]), np.array(answers["reduced"]))
    print(
        f"angle between the two answers: median {np.median(between):.3f} deg, 99th percentile "
        f"{np.percentile(between, 99):.3f}, largest {np.max(between):.3f}"
    )
    engine.close()


if __name__ == "__main__":
    main()
