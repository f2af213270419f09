"""Rotation core speed against its floor: ``rotate`` and ``rotate_depth`` (map included) as a
ratio of bare ``cv2.remap`` on a precomputed map, at 4096x2048 and 2048x1024.

One thread everywhere (``cv2.setNumThreads(1)``, ``threads=1``), as the service runs one
request. The panorama is a real photo from ``--image`` (area-resized to each size) or a
blurred noise image; the depth map is a smooth field with steps. The bare remap gets the
float32 map (``sampling_map``) and, for comparison, the same map in OpenCV's fixed-point
form. Each figure is the median of ``--repeats`` runs after one warm-up; ``--equilib``
compares pyequilib (needs the bench extra).

    python -m bench.bench_rotation --image ../shared/data/hdri/mfecane__shadercity__art_studio.jpg
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

from bench.timing import median_ms
from service.evaluation import poses
from service.geometry import sphere
from service.geometry.resample import rotate, rotate_depth, sampling_map
from service.io import pixels


def panorama(image_path: str | None, height: int) -> np.ndarray:
    if image_path:
        return pixels.resize_image(poses.load_rgb_panorama(image_path), (height, 2 * height))
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, (height, 2 * height, 3), dtype=np.uint8)
    return cv2.GaussianBlur(noise, (5, 5), 0)


def depth_field(height: int) -> np.ndarray:
    d = sphere.equirect_directions(height, 2 * height)
    depth = (3.0 + d[..., 0] + 0.5 * d[..., 2]).astype(np.float32)
    depth[(d[..., 1] > 0.4) & (d[..., 2] < 0.2)] = 1.5
    return depth


def measure(image: np.ndarray, depth: np.ndarray, rotation: np.ndarray, repeats: int) -> None:
    """Print the bare remaps, ``rotate`` and ``rotate_depth`` of one size."""
    height, width = image.shape[:2]
    map_u, map_v = sampling_map(rotation, (height, width), (height, width))
    fixed = cv2.convertMaps(map_u, map_v, cv2.CV_16SC2)
    wrap = cv2.BORDER_WRAP
    remap_ms = median_ms(
        lambda: cv2.remap(image, map_u, map_v, cv2.INTER_LINEAR, borderMode=wrap), repeats
    )
    fixed_ms = median_ms(
        lambda: cv2.remap(image, *fixed, cv2.INTER_LINEAR, borderMode=wrap), repeats
    )
    rotate_ms = median_ms(lambda: rotate(image, rotation), repeats)
    depth_ms = median_ms(lambda: rotate_depth(depth, rotation), repeats)
    print(f"{width}x{height} RGB uint8, bilinear, pitch 30 roll 20:")
    print(f"  cv2.remap, precomputed float map:  {remap_ms:8.1f} ms")
    print(f"  cv2.remap, precomputed fixed map:  {fixed_ms:8.1f} ms")
    print(f"  rotate (map + remap):              {rotate_ms:8.1f} ms  {rotate_ms / remap_ms:.2f}x")
    print(f"  rotate_depth (float32 depth):      {depth_ms:8.1f} ms  {depth_ms / remap_ms:.2f}x")


def equilib_ms(image: np.ndarray) -> float:
    """pyequilib's ``equi2equi`` (numpy) on the same image and rotation, median of 3."""
    from equilib import equi2equi

    height, width = image.shape[:2]
    chw = np.ascontiguousarray(image.transpose(2, 0, 1))
    rots = {"roll": np.radians(20.0), "pitch": np.radians(30.0), "yaw": 0.0}
    return median_ms(lambda: equi2equi(chw, rots, mode="bilinear", height=height, width=width), 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", default=None, help="an upright panorama")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--equilib", action="store_true", help="also time pyequilib")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(30.0, 20.0))
    print(f"one thread; {'photo ' + args.image if args.image else 'blurred noise'}")
    for height in (2048, 1024):
        image = panorama(args.image, height)
        measure(image, depth_field(height), rotation, args.repeats)
        if args.equilib:
            print(f"  pyequilib equi2equi (numpy):       {equilib_ms(image):8.1f} ms")
    print(f"numpy {np.__version__}, opencv {cv2.__version__}")


if __name__ == "__main__":
    main()
