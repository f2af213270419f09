"""Training and selection samples for the upright models.

Upright sources (real panoramas of the training split, ``service.datasets``, and synthetic
scenes) are kept in a *bank*: every source once at a working size of twice the model input,
RGB uint8, as a memmap in the run's folder. Training samples are drawn on the fly: a source,
a pose, and with probability ``condition_share`` a capture condition (``service.conditions``,
uniform over the conditions other than ``none``); the source is tilted at the working size
through the rotation core and area-downscaled to the model input. So every sample is a new
pose. Two pose laws:

- ``uniform_pose``: up vectors uniform on the sphere (VectorUp, AnglesUp);
- ``axis_pose``: one of the six signed axes, jittered (the axis classifier): its label is the
  index of the nearest axis in ``AXES``.

The fixed samples of a *pose cache* (``build_pose_cache``: one Fibonacci lattice over the
sources, ``poses.dealt_poses``) serve for checkpoint selection and for calibrating the int8
copy. The free exact augmentations (column shift, mirror) and the photometric ones are applied
per batch in ``training.augment``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.evaluation import conditions, datasets, poses
from service.evaluation.datasets import RealPanorama
from service.geometry import sphere
from service.io import pixels
from service.synthetic import generate

SourceLoader = Callable[[], np.ndarray]
PoseLaw = Callable[[np.random.Generator], np.ndarray]
AXES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
)
"""The six signed axes, in the order of the axis classifier's outputs: +x, -x, +y, -y, +z, -z."""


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
    vectors: np.ndarray,
    hw: tuple[int, int],
    seed: int,
    label: str,
    condition_share: float = 0.0,
) -> PoseCache:
    """Tilt every source i to the poses ``vectors[i]`` ((sources, poses, 3), e.g.
    ``poses.dealt_poses``) and cache them under ``directory``; a share ``condition_share`` of
    them is captured under a random condition (seeded by ``seed``). An existing complete cache
    is reused as it is.
    """
    meta_path = directory / "meta.json"
    if meta_path.is_file():
        return open_pose_cache(directory)
    directory.mkdir(parents=True, exist_ok=True)
    poses_per_source = vectors.shape[1]
    count = len(sources) * poses_per_source
    images = np.lib.format.open_memmap(
        directory / "images.npy", mode="w+", dtype=np.uint8, shape=(count, *hw, 3)
    )
    rng = np.random.default_rng(seed)
    names = []
    for index, (name, load) in enumerate(tqdm(sources, desc=label)):
        upright = load()
        for k in range(poses_per_source):
            condition = random_condition(rng, condition_share)
            images[index * poses_per_source + k] = conditions.captured(
                upright, vectors[index, k], condition, rng, hw
            )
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


def build_bank(
    path: Path, sources: list[tuple[str, SourceLoader]], height: int, label: str
) -> np.ndarray:
    """Every source once, upright, area-resized to (height, 2 * height): (N, H, 2H, 3) uint8,
    cached as ``path`` (reused when complete)."""
    done = path.with_suffix(".done")
    if done.is_file():
        return np.load(path, mmap_mode="r")
    bank = np.lib.format.open_memmap(
        path, mode="w+", dtype=np.uint8, shape=(len(sources), height, 2 * height, 3)
    )
    for index, (_, load) in enumerate(tqdm(sources, desc=label)):
        bank[index] = pixels.resize_image(load(), (height, 2 * height))
    bank.flush()
    done.write_text(json.dumps([name for name, _ in sources]))
    return np.load(path, mmap_mode="r")


def uniform_pose(rng: np.random.Generator) -> np.ndarray:
    """An up vector uniform on the sphere."""
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def axis_pose(
    rng: np.random.Generator, jitter_deg: tuple[float, float] = (3.0, 12.0)
) -> np.ndarray:
    """One of the six signed axes, turned by a random angle in a random direction: up to
    ``jitter_deg[0]`` degrees in 70% of the samples (a frame from lines), else up to
    ``jitter_deg[1]`` (a CNN's estimate)."""
    axis = AXES[int(rng.integers(len(AXES)))]
    limit = jitter_deg[0] if rng.random() < 0.7 else jitter_deg[1]
    angle = np.radians(rng.uniform(0.0, limit))
    other = uniform_pose(rng)
    side = np.cross(axis, other)
    side /= np.linalg.norm(side)
    return np.cos(angle) * axis + np.sin(angle) * side


def nearest_axis(vectors: np.ndarray) -> np.ndarray:
    """Index in ``AXES`` of the axis nearest to each of (N, 3) vectors."""
    return np.argmax(vectors @ AXES.T, axis=1)


def random_condition(rng: np.random.Generator, share: float) -> str:
    """``none``, or with probability ``share`` a condition drawn uniformly from the others."""
    if rng.random() >= share:
        return "none"
    return str(rng.choice(conditions.CONDITIONS[1:]))


@dataclass(frozen=True)
class SelectionSamples:
    """Tilted poses of panoramas no model trained on (``from_data``: the training split's
    selection fold, ``datasets.selection_fold``, and its ``camera/`` photos, which the models
    never saw), a share ``condition_share`` under a random capture condition, then
    ``synthetic`` scenes from seed ``first_scene`` (indoor and outdoor in turn) that no model
    saw: what parameters and the confidence calibration are chosen on, never the validation
    split. ``tilts``: the protocols of ``poses.TILT_PROTOCOLS`` the poses follow, in turn (pose
    k of a panorama the k-th modulo their number; synthetic scenes in turn too). Iterating
    yields (tilted RGB panorama, true up vector, condition name or ``synthetic``, source type:
    the panorama's ``source_type``, ``render`` for a synthetic scene)."""

    panoramas: list[RealPanorama]
    poses: int
    condition_share: float
    synthetic: int
    first_scene: int
    seed: int
    tilts: tuple[str, ...] = ("sphere",)

    @classmethod
    def from_data(
        cls,
        data_dirs: list[str],
        poses_per_panorama: int,
        condition_share: float,
        synthetic: int,
        first_scene: int,
        seed: int,
        tilts: tuple[str, ...] = ("sphere",),
    ) -> SelectionSamples:
        """The selection fold of the panorama folders ``data_dirs`` (each with SOURCES.tsv),
        then the training split's ``camera/`` photos."""
        train, _ = datasets.split_real(datasets.real_panoramas(*data_dirs))
        return cls(
            datasets.held_out_fold(train),
            poses_per_panorama,
            condition_share,
            synthetic,
            first_scene,
            seed,
            tilts,
        )

    def __len__(self) -> int:
        return len(self.panoramas) * self.poses + self.synthetic

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray, str, str]]:
        lattices = {
            t: poses.protocol_poses(t, self.poses, len(self.panoramas), self.seed)
            for t in self.tilts
        }
        rng = np.random.default_rng(self.seed)
        for i, panorama in enumerate(self.panoramas):
            upright = poses.load_rgb_panorama(panorama.path)
            for k in range(self.poses):
                protocol = self.tilts[k % len(self.tilts)]
                v = lattices[protocol][i, k]
                view = poses.level_view(upright, rng) if protocol == "level" else upright
                condition = random_condition(rng, self.condition_share)
                captured = conditions.captured(view, v, condition, rng)
                yield captured, v, condition, panorama.source_type
        count = max(self.synthetic, 1)
        scene_poses = {  # over the sphere: the plain lattice (earlier releases' scene poses)
            t: sphere.fibonacci_upright_vectors(count)
            if t == "sphere"
            else poses.protocol_poses(t, count, 1, self.seed)[0]
            for t in self.tilts
        }
        for k in range(self.synthetic):
            kind = "indoor" if k % 2 else "outdoor"
            scene = generate(self.first_scene + k, height=512, kind=kind).rgb
            v = scene_poses[self.tilts[k % len(self.tilts)]][k]
            yield poses.tilt(scene, v), v, "synthetic", "render"


def tilted_batches(
    banks: list[tuple[np.ndarray, float]],
    batch_size: int,
    hw: tuple[int, int],
    pose: PoseLaw,
    condition_share: float,
    rng: np.random.Generator,
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Endless (images (B, H, W, 3) uint8, vectors (B, 3)) batches drawn on the fly.

    ``banks``: (bank, share of the samples); each sample picks a bank by share, a source at
    random, a pose from ``pose`` and a condition (``random_condition``).
    """
    shares = np.array([share for _, share in banks], dtype=float)
    shares /= shares.sum()
    while True:
        images, vectors = [], []
        for _ in range(batch_size):
            bank = banks[int(rng.choice(len(banks), p=shares))][0]
            source = np.asarray(bank[int(rng.integers(len(bank)))])
            v = pose(rng)
            condition = random_condition(rng, condition_share)
            images.append(conditions.captured(source, v, condition, rng, hw))
            vectors.append(v)
        yield np.stack(images), np.stack(vectors)
