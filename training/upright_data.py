"""Training and validation samples for the upright models.

Upright sources (real panoramas from ``SOURCES.tsv``, split by source repository, and synthetic
scenes) are tilted to poses of a Fibonacci lattice, so that every tilt is equally represented:
rotated at the source's full resolution through the rotation core, then area-downscaled to the
model input. The result is cached once on disk as a uint8 memmap; the free exact augmentations
(column shift, mirror) and the photometric ones are applied per batch in ``training.augment``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service import poses
from service.datasets import RealPanorama
from service.progress import progress
from service.synthetic import generate

SourceLoader = Callable[[], np.ndarray]


@dataclass(frozen=True)
class PoseCache:
    """Cached tilted samples: ``images`` (N, H, W, 3) uint8 memmap, ``vectors`` (N, 3)."""

    images: np.ndarray
    vectors: np.ndarray
    sources: list[str]

    def __len__(self) -> int:
        return len(self.vectors)


def build_pose_cache(
    directory: Path,
    sources: list[tuple[str, SourceLoader]],
    poses_per_source: int,
    hw: tuple[int, int],
    seed: int,
    label: str,
) -> PoseCache:
    """Tilt every source to ``poses_per_source`` poses and cache them under ``directory``.

    The poses are ``poses.dealt_poses``: one Fibonacci lattice over all sources together, so
    that every tilt is equally represented. An existing complete cache is reused as it is.
    """
    meta_path = directory / "meta.json"
    if meta_path.is_file():
        return open_pose_cache(directory)
    directory.mkdir(parents=True, exist_ok=True)
    count = len(sources) * poses_per_source
    vectors = poses.dealt_poses(poses_per_source, len(sources), seed)
    images = np.lib.format.open_memmap(
        directory / "images.npy", mode="w+", dtype=np.uint8, shape=(count, *hw, 3)
    )
    names = []
    for index, (name, load) in enumerate(progress(sources, label=label)):
        upright = load()
        for k in range(poses_per_source):
            images[index * poses_per_source + k] = poses.tilt(upright, vectors[index, k], hw)
        names.extend([name] * poses_per_source)
    images.flush()
    np.save(directory / "vectors.npy", vectors.reshape(count, 3))
    meta_path.write_text(json.dumps({"count": count, "hw": list(hw), "sources": names}))
    return open_pose_cache(directory)


def open_pose_cache(directory: Path) -> PoseCache:
    """Open a cache written by ``build_pose_cache`` (images memory-mapped read-only)."""
    meta = json.loads((directory / "meta.json").read_text())
    return PoseCache(
        images=np.load(directory / "images.npy", mmap_mode="r"),
        vectors=np.load(directory / "vectors.npy"),
        sources=meta["sources"],
    )


def real_sources(panoramas: list[RealPanorama]) -> list[tuple[str, SourceLoader]]:
    """(name, loader) pairs for real panoramas (loaded lazily, one at a time)."""
    return [(p.path.name, lambda p=p: poses.load_rgb_panorama(p.path)) for p in panoramas]


def synthetic_sources(
    count: int, seed: int, height: int, kind: str = "mixed"
) -> list[tuple[str, SourceLoader]]:
    """(name, loader) pairs for ``count`` synthetic upright scenes, seeds ``seed + i``."""

    def load(scene_seed: int) -> np.ndarray:
        return generate(scene_seed, height=height, kind=kind).rgb

    return [(f"synthetic-{seed + i}", lambda s=seed + i: load(s)) for i in range(count)]


def batches(
    cache: PoseCache, batch_size: int, rng: np.random.Generator
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Endless shuffled (images, vectors) batches from a cache."""
    while True:
        order = rng.permutation(len(cache))
        for start in range(0, len(order) - batch_size + 1, batch_size):
            index = np.sort(order[start : start + batch_size])
            yield np.asarray(cache.images[index]), cache.vectors[index]
