"""Upright synthetic RGB-D scenes for the depth model, rendered once into a disk cache.

Depth is rendered at the model's resolution directly (no downscaling of depth, which would
mix surfaces). Training is upright up to a small tilt: ``small_tilt`` turns a share of the
samples by at most psi (14 degrees, below which the pipeline does not rotate) about a random
horizontal axis, image and depth by the same rotation (depth-safe), so that the model holds
where the pipeline leaves the input as it came; larger tilts stay out of its training, so
that their effect on it is real.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.geometry import resample, sphere
from service.synthetic import generate


@dataclass(frozen=True)
class DepthCache:
    """``rgb`` (N, H, W, 3) uint8 and ``depth`` (N, H, W) float32 metres, memory-mapped."""

    rgb: np.ndarray
    depth: np.ndarray

    def __len__(self) -> int:
        return len(self.rgb)


def build_depth_cache(
    directory: Path, count: int, first_seed: int, height: int, kind: str
) -> DepthCache:
    """Render scenes ``first_seed .. first_seed + count - 1`` (reused once complete)."""
    meta = directory / "meta.json"
    if not meta.is_file():
        directory.mkdir(parents=True, exist_ok=True)
        shape = (count, height, 2 * height)
        rgb = np.lib.format.open_memmap(directory / "rgb.npy", "w+", np.uint8, (*shape, 3))
        depth = np.lib.format.open_memmap(directory / "depth.npy", "w+", np.float32, shape)
        for i in tqdm(range(count), desc=f"rendering {directory.name}"):
            scene = generate(first_seed + i, height=height, kind=kind)
            rgb[i], depth[i] = scene.rgb, scene.depth
        rgb.flush()
        depth.flush()
        meta.write_text(json.dumps({"count": count, "first_seed": first_seed, "kind": kind}))
    return DepthCache(
        np.load(directory / "rgb.npy", mmap_mode="r"),
        np.load(directory / "depth.npy", mmap_mode="r"),
    )


def depth_batches(
    cache: DepthCache, batch_size: int, rng: np.random.Generator
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Endless shuffled batches with a random yaw (column shift) and mirror per sample;
    ``ValueError`` if the cache holds fewer scenes than one batch."""
    if batch_size > len(cache):
        raise ValueError(f"batches of {batch_size} need as many scenes; the cache has {len(cache)}")
    while True:
        order = rng.permutation(len(cache))
        for start in range(0, len(order) - batch_size + 1, batch_size):
            images, depths = [], []
            for index in order[start : start + batch_size]:
                shift = int(rng.integers(cache.rgb.shape[2]))
                image = np.roll(cache.rgb[index], shift, axis=1)
                depth = np.roll(cache.depth[index], shift, axis=1)
                if rng.random() < 0.5:
                    image, depth = image[:, ::-1], depth[:, ::-1]
                images.append(image)
                depths.append(depth)
            yield np.stack(images), np.stack(depths)


def small_tilt_rotation(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """A rotation by a uniform angle in [0, ``max_deg``] degrees about a random horizontal axis."""
    azimuth = rng.uniform(0.0, 2.0 * np.pi)
    return sphere.tilt_matrix(azimuth, np.radians(rng.uniform(0.0, max_deg)))


def small_tilt(
    image: np.ndarray, depth: np.ndarray, rng: np.random.Generator, max_deg: float, share: float
) -> tuple[np.ndarray, np.ndarray]:
    """With probability ``share``, image and depth turned by ``small_tilt_rotation``."""
    if max_deg <= 0 or rng.random() >= share:
        return image, depth
    rotation = small_tilt_rotation(rng, max_deg)
    image = resample.rotate(np.ascontiguousarray(image), rotation)
    return image, resample.rotate_depth(np.ascontiguousarray(depth), rotation)
