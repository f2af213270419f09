"""Rotation core speed: ``rotate`` (map + remap) against ``cv2.remap`` alone and pyequilib.

Rotates a 4096x2048 RGB uint8 panorama with bilinear interpolation. ``cv2.remap`` alone runs on
a map computed beforehand; ``rotate`` includes computing the map, the pole/seam padding and the
remap; pyequilib's ``equi2equi`` (numpy backend) gets the same image and rotation.
Each figure is the median of ``--repeats`` runs after one warm-up.

    python bench/bench_rotation.py [--repeats 15] [--equilib-repeats 3]
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np
from timing import median_ms

from service.geometry.resample import rotate, sampling_map
from service.geometry.sphere import align_rotation, pitch_roll_to_vector


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--equilib-repeats", type=int, default=3)
    parser.add_argument("--height", type=int, default=2048)
    args = parser.parse_args()

    height, width = args.height, 2 * args.height
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(rng.integers(0, 256, (height, width, 3), dtype=np.uint8), (5, 5), 0)
    pitch_deg, roll_deg = 30.0, 20.0
    rotation = align_rotation(pitch_roll_to_vector(pitch_deg, roll_deg))
    map_u, map_v = sampling_map(rotation, (height, width), (height, width))

    remap_ms = median_ms(
        lambda: cv2.remap(image, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP),
        args.repeats,
    )
    rotate_ms = median_ms(lambda: rotate(image, rotation), args.repeats)
    print(f"image {width}x{height} RGB uint8, bilinear, pitch {pitch_deg} roll {roll_deg} deg")
    print(f"cv2.remap alone (precomputed map): {remap_ms:8.1f} ms")
    print(
        f"upright360 rotate (map + remap):   {rotate_ms:8.1f} ms  "
        f"({rotate_ms / remap_ms:.2f}x remap)"
    )

    from equilib import equi2equi

    chw = np.ascontiguousarray(image.transpose(2, 0, 1))
    rots = {"roll": np.radians(roll_deg), "pitch": np.radians(pitch_deg), "yaw": 0.0}
    equilib_ms = median_ms(
        lambda: equi2equi(chw, rots, mode="bilinear", height=height, width=width),
        args.equilib_repeats,
    )
    print(
        f"pyequilib equi2equi (numpy):       {equilib_ms:8.1f} ms  "
        f"({equilib_ms / rotate_ms:.1f}x slower than rotate)"
    )
    print(f"cv2 threads {cv2.getNumThreads()}, numpy {np.__version__}, opencv {cv2.__version__}")


if __name__ == "__main__":
    main()
