"""Training crops for the views model (``service.inference.views``): the cube faces of a frame
near the world's, cut from captured panoramas as the service cuts them.

A *capture* is a source panorama (upright; real panoramas of the training split, or synthetic
scenes) tilted to a pose and captured under conditions (``service.evaluation.conditions``):
a scene condition with probability ``scene_share`` (uniform over them: caps, bands, tripods,
nadir logos, shadows, glossy floors, dark ceilings, dark captures) and a capture condition with
probability ``capture_share`` (``camera`` 70%, ``jpeg`` and ``small`` 15% each). The poses are
level (a random yaw and mirror, up exactly +z) 35%, handheld (3-30 degrees) 35%, over the
sphere 30%. Its *frame* is the world's frame turned about the true up by a random angle, with
a random one of its six axes made up, then jittered: within 2 degrees in 60% of the captures
(a room frame from lines), else within 20 (a CNN's line-free answer). The capture's six faces
are the crops, each labelled by the world's up in the face's camera frame (``view_labels``).

The crops of all sources are written to one bank under a folder, source by source, so that an
interrupted build resumes where it stopped: ``crops.npy`` (N, S, S, 3) uint8, ``up.npy``
(N, 3) float32, ``source.npy`` (N,) int32 (an index into ``sources.json``, which also gives
each source's name, part and kind).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.evaluation import conditions, poses
from service.geometry import sphere
from service.inference.axis import AXES
from service.inference.views import FACES, frame_views, view_labels, working_image

SCENE_SHARE = 0.5
CAPTURE_SHARE = 0.6
CAPTURE_WEIGHTS = {"camera": 0.7, "jpeg": 0.15, "small": 0.15}
PROTOCOL_WEIGHTS = {"level": 0.35, "handheld": 0.35, "sphere": 0.3}
LINE_JITTER_DEG, LINE_FREE_JITTER_DEG, LINE_SHARE = 2.0, 20.0, 0.6


@dataclass(frozen=True)
class CropSource:
    """A source of captures: its ``name``, the ``part`` of the data it belongs to (``fit``,
    ``selection``, ``camera``, ``synthetic``), indoor/outdoor ``kind``, how many
    ``captures`` and a loader of its upright RGB panorama."""

    name: str
    part: str
    kind: str
    captures: int
    load: Callable[[], np.ndarray]


def random_pose(rng: np.random.Generator) -> tuple[str, np.ndarray]:
    """A protocol drawn by ``PROTOCOL_WEIGHTS`` and an up vector under it."""
    names = list(PROTOCOL_WEIGHTS)
    protocol = names[int(rng.choice(len(names), p=list(PROTOCOL_WEIGHTS.values())))]
    if protocol == "level":
        return protocol, sphere.UP.copy()
    if protocol == "handheld":
        tilt = math.radians(rng.uniform(*poses.HANDHELD_TILT_DEG))
        azimuth = rng.uniform(0.0, 2.0 * math.pi)
        return protocol, sphere.tilt_matrix(azimuth, tilt).T @ sphere.UP
    v = rng.normal(size=3)
    return protocol, v / np.linalg.norm(v)


def random_condition(rng: np.random.Generator) -> str:
    """A scene condition, a capture condition, both (``scene+capture``) or ``none``."""
    scene = str(rng.choice(conditions.SCENE_CONDITIONS)) if rng.random() < SCENE_SHARE else None
    capture = None
    if rng.random() < CAPTURE_SHARE:
        names = list(CAPTURE_WEIGHTS)
        capture = names[int(rng.choice(len(names), p=list(CAPTURE_WEIGHTS.values())))]
    return "+".join(name for name in (scene, capture) if name) or "none"


def random_rotation(rng: np.random.Generator, limit_deg: float) -> np.ndarray:
    """A rotation by an angle uniform in [0, ``limit_deg``] about a random axis."""
    axis = rng.normal(size=3)
    return sphere.axis_angle_matrix(axis, math.radians(rng.uniform(0.0, limit_deg)))


def frame_near(up: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A candidate frame (a rotation taking its axes to x, y, z) whose random axis lies near
    the true ``up``: the world's frame turned about ``up`` at random, jittered."""
    target = AXES[int(rng.integers(len(AXES)))]
    to_target = sphere.align_rotation(target).T  # takes z to the target axis
    yaw = sphere.yaw_matrix(rng.uniform(0.0, 2.0 * math.pi))
    limit = LINE_JITTER_DEG if rng.random() < LINE_SHARE else LINE_FREE_JITTER_DEG
    return random_rotation(rng, limit) @ to_target @ yaw @ sphere.align_rotation(up)


def capture_crops(
    upright: np.ndarray, rng: np.random.Generator, fov_deg: float, size: int
) -> tuple[np.ndarray, np.ndarray, str]:
    """One capture of an ``upright`` panorama: (6 crops (6, S, S, 3), their labels (6, 3), the
    condition's name)."""
    protocol, v = random_pose(rng)
    if protocol == "level":
        upright = poses.level_view(upright, rng)
    condition = random_condition(rng)
    captured = working_image(conditions.captured(upright, v, condition, rng))
    frame = frame_near(v, rng)
    return frame_views(captured, frame, fov_deg, size), view_labels(frame, v), condition


def build_crop_bank(
    directory: Path, sources: list[CropSource], fov_deg: float, size: int, seed: int
) -> None:
    """Write every source's captures to the bank in ``directory`` (module docstring),
    resuming after the last complete source; capture k of source i is seeded by (seed, i, k)."""
    directory.mkdir(parents=True, exist_ok=True)
    total = sum(s.captures for s in sources) * len(FACES)
    meta = {
        "fov_deg": fov_deg,
        "size": size,
        "seed": seed,
        "count": total,
        "sources": [{"name": s.name, "part": s.part, "kind": s.kind} for s in sources],
    }
    meta_path, progress_path = directory / "sources.json", directory / "progress.json"
    if meta_path.is_file() and json.loads(meta_path.read_text()) != meta:
        raise ValueError(f"{directory} holds a different crop bank; use another folder")
    meta_path.write_text(json.dumps(meta))
    mode = "r+" if (directory / "crops.npy").is_file() else "w+"
    crops = np.lib.format.open_memmap(
        directory / "crops.npy", mode=mode, dtype=np.uint8, shape=(total, size, size, 3)
    )
    up = np.lib.format.open_memmap(
        directory / "up.npy", mode=mode, dtype=np.float32, shape=(total, 3)
    )
    owner = np.lib.format.open_memmap(
        directory / "source.npy", mode=mode, dtype=np.int32, shape=(total,)
    )
    done = json.loads(progress_path.read_text())["sources"] if progress_path.is_file() else 0
    start = sum(s.captures for s in sources[:done]) * len(FACES)
    for index in tqdm(range(done, len(sources)), desc="crops", initial=done, total=len(sources)):
        source = sources[index]
        upright = source.load()
        for k in range(source.captures):
            rng = np.random.default_rng([seed, index, k])
            views, labels, _ = capture_crops(upright, rng, fov_deg, size)
            rows = slice(start, start + len(FACES))
            crops[rows], up[rows], owner[rows] = views, labels, index
            start += len(FACES)
        crops.flush(), up.flush(), owner.flush()
        progress_path.write_text(json.dumps({"sources": index + 1}))


@dataclass(frozen=True)
class CropBank:
    """A complete bank, memory-mapped: ``crops`` (N, S, S, 3), ``up`` (N, 3) in each crop's
    camera frame, ``source`` (N,), and ``sources`` (name, part, kind per source)."""

    crops: np.ndarray
    up: np.ndarray
    source: np.ndarray
    sources: list[dict]
    fov_deg: float

    @property
    def labels(self) -> np.ndarray:
        """(N,) the class of each crop: the ``AXES`` index nearest its up."""
        return np.argmax(np.asarray(self.up) @ AXES.T, axis=1)

    def part(self, name: str) -> np.ndarray:
        """Indices of the crops of sources in part ``name``."""
        parts = np.array([s["part"] for s in self.sources])
        return np.flatnonzero(parts[np.asarray(self.source)] == name)


def open_crop_bank(directory: Path) -> CropBank:
    """A bank written completely by ``build_crop_bank``; ``ValueError`` when it is not."""
    meta = json.loads((directory / "sources.json").read_text())
    progress = json.loads((directory / "progress.json").read_text())
    if progress["sources"] != len(meta["sources"]):
        raise ValueError(f"{directory}: crop bank incomplete ({progress['sources']} sources)")
    return CropBank(
        np.load(directory / "crops.npy", mmap_mode="r"),
        np.load(directory / "up.npy", mmap_mode="r"),
        np.load(directory / "source.npy", mmap_mode="r"),
        meta["sources"],
        float(meta["fov_deg"]),
    )
