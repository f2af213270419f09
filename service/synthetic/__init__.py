"""Synthetic RGB-D equirectangular panoramas with exact depth and an exact up vector.

``generate(seed, height, kind)`` builds a random scene (``scene.py``), casts the ray of every
pixel centre in closed form (``raycast.py``, the rotation core's pixel convention), textures
(``textures.py``) and lights it (``shading.py``). Scenes are upright: their up vector is
(0, 0, 1). Depth is float32 metres along each ray, 0 where invalid (the sky). A tilted
version, I_v(d) = I_up(Q(v) d), is made with the rotation core (``tilt``).
Everything is deterministic given the seed and independent of the resolution. May import
``service.geometry`` and ``service.io``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from service.geometry.resample import rotate, rotate_depth
from service.geometry.sphere import UP, align_rotation, as_unit_vector
from service.io import codecs
from service.synthetic import raycast, shading
from service.synthetic.scene import Scene, random_indoor, random_outdoor

KINDS = ("indoor", "outdoor", "mixed")
MIXED_OUTDOOR_SHARE = 0.25


@dataclass
class SyntheticScene:
    """One generated panorama.

    ``rgb``: (H, 2H, 3) uint8 sRGB; ``depth``: (H, 2H) float32 metres along the ray, 0 =
    invalid (sky); ``up``: (3,) unit up vector in the image's frame; ``params``: the scene
    description and seed, JSON-serialisable; ``scene``: the ``Scene`` itself.
    """

    rgb: np.ndarray
    depth: np.ndarray
    up: np.ndarray
    params: dict[str, Any]
    scene: Scene | None = field(default=None, repr=False)


def describe(seed: int, kind: str = "indoor") -> Scene:
    """The random scene of ``seed`` (no rendering); ``kind`` is indoor, outdoor or mixed."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}. Got {kind!r}.")
    rng = np.random.default_rng([seed, 0])
    if kind == "mixed":
        kind = "outdoor" if rng.random() < MIXED_OUTDOOR_SHARE else "indoor"
    return random_indoor(rng, seed) if kind == "indoor" else random_outdoor(rng, seed)


def render(scene: Scene, height: int = 512) -> SyntheticScene:
    """Ray-cast and shade ``scene`` as an upright H x 2H panorama."""
    if height < 2:
        raise ValueError(f"height must be at least 2. Got {height}.")
    hits = raycast.cast(scene, height)
    rgb = shading.shade(scene, hits, np.random.default_rng([scene.seed, 1]))
    params = {"seed": scene.seed, "height": height, "width": 2 * height, **scene.to_dict()}
    return SyntheticScene(rgb, hits.depth, UP.copy(), params, scene)


def generate(seed: int, height: int = 512, kind: str = "indoor") -> SyntheticScene:
    """Generate the upright panorama of ``seed`` at H = ``height`` (W = 2H).

    The same seed gives the same scene at every resolution and identical arrays at the same
    resolution.
    """
    return render(describe(seed, kind), height)


def tilt(scene: SyntheticScene, up: np.ndarray | list[float] | tuple[float, ...]) -> SyntheticScene:
    """The panorama as if its up vector were ``up``: I_v(d) = I_up(Q(v) d).

    Colour is resampled bilinearly and depth depth-safely, both by the rotation core
    (``rotate(I, Q(v)^T)``, ``rotate_depth``).
    """
    v = as_unit_vector(up)
    matrix = align_rotation(v).T
    params = dict(scene.params)
    params["up"] = v.tolist()
    return SyntheticScene(
        rotate(scene.rgb, matrix), rotate_depth(scene.depth, matrix), v, params, scene.scene
    )


def save(scene: SyntheticScene, out_dir: str | Path, name: str) -> list[Path]:
    """Write ``name``.png (RGB), ``name``.exr (depth, channel Y, metres) and ``name``.json."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}.png", out / f"{name}.exr", out / f"{name}.json"]
    codecs.write_image(paths[0], scene.rgb)
    codecs.write_depth_exr(paths[1], scene.depth)
    meta = {
        "seed": scene.params["seed"],
        "up": [float(c) for c in scene.up],
        "depth": "metres along the ray, float32 EXR channel Y, 0 = invalid",
        "params": scene.params,
    }
    paths[2].write_text(json.dumps(meta, indent=1))
    return paths


__all__ = ["KINDS", "SyntheticScene", "describe", "generate", "render", "save", "tilt"]
