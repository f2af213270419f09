"""Training and validation samples for the upright models.

Upright sources (real panoramas from ``SOURCES.tsv``, split by source repository, and synthetic
scenes) are tilted to poses of a Fibonacci lattice, so that every tilt is equally represented:
rotated at the source's full resolution through the rotation core, then area-downscaled to the
model input. The result is cached once on disk as a uint8 memmap; the free exact augmentations
(column shift, mirror) and the photometric ones are applied per batch in ``training.augment``.

Wedge mixes (``wedge_mix_batches``) make new upright scenes out of the few real ones: meridian
wedges of two or three upright panoramas side by side, tilted on the fly.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service import poses, preprocess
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


def load_uprights(sources: list[tuple[str, SourceLoader]], hw: tuple[int, int]) -> list[np.ndarray]:
    """The sources as upright RGB uint8 at twice ``hw`` (the size wedge mixes rotate at)."""
    size = (2 * hw[0], 2 * hw[1])
    return [preprocess.resize_for_model(load(), size) for _, load in sources]


def wedge_mix(uprights: list[np.ndarray], rng: np.random.Generator) -> np.ndarray:
    """Meridian wedges of 2 or 3 different upright panoramas side by side (still upright).

    Each source is first turned by a random yaw (whole columns), then the columns are cut at
    random places and each wedge is taken from its own source. A wedge of an upright panorama
    is upright, so the mix is upright too: its up vector is +z.
    """
    count = int(rng.integers(2, 4))
    chosen = rng.choice(len(uprights), size=count, replace=False)
    width = uprights[0].shape[1]
    cuts = np.sort(rng.choice(np.arange(1, width), size=count - 1, replace=False))
    owner = np.searchsorted(cuts, np.arange(width), side="right")  # wedge of each column
    mix = np.empty_like(uprights[0])
    for wedge, source in enumerate(chosen):
        turned = np.roll(uprights[source], int(rng.integers(width)), axis=1)
        mix[:, owner == wedge] = turned[:, owner == wedge]
    return mix


def wedge_mix_batches(
    uprights: list[np.ndarray], batch_size: int, hw: tuple[int, int], rng: np.random.Generator
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Endless (images, vectors) batches of ``wedge_mix`` scenes, each tilted to a new pose.

    The up vectors are uniform on the sphere (every tilt equally likely, as the caches'
    Fibonacci lattice makes them); the mix is rotated at its own size (twice ``hw``), then
    area-downscaled to ``hw``.
    """
    while True:
        vectors = rng.normal(size=(batch_size, 3))
        vectors /= np.linalg.norm(vectors, axis=1, keepdims=True)
        images = [poses.tilt(wedge_mix(uprights, rng), v, hw) for v in vectors]
        yield np.stack(images), vectors
