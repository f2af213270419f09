"""Random scene descriptions for the synthetic panorama generator.

A scene is a set of simple solids in a world frame whose z axis points up (against gravity) and
whose unit is the metre; the floor (or the ground) is the plane z = 0 and the camera is a point
``camera`` above it. Every solid is a vertical prism (a convex polygon footprint, or a circle,
extruded from ``z0`` to ``z1``) or a sphere, so that rays can be cast in closed form.

Everything here is plain data (lists of floats) so that ``Scene.to_dict`` is JSON-serialisable
and a scene can be rebuilt from its seed: all randomness comes from one ``numpy.random.Generator``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Point = list[float]


@dataclass
class Material:
    """A procedural material: ``kind`` names the texture recipe in ``textures.py``.

    ``colors`` are sRGB triples in [0, 1]; ``texels_per_m`` is the texture scale along the
    surface's (u, v) coordinates; ``emission`` > 0 makes the surface a light (radiance in the
    same units as the lights' intensity); ``gloss`` in [0, 1] scales specular highlights.
    """

    kind: str
    colors: list[list[float]]
    texels_per_m: list[float]
    variant: int = 0
    emission: float = 0.0
    gloss: float = 0.0


@dataclass
class Prism:
    """A vertical prism: convex CCW ``footprint`` (x, y) in metres, or a circle (``center``,
    ``radius`` > 0) when ``footprint`` is empty, extruded over ``z0 <= z <= z1``."""

    footprint: list[Point]
    z0: float
    z1: float
    material: int
    cap_material: int
    item: int = -1
    center: Point = field(default_factory=lambda: [0.0, 0.0])
    radius: float = 0.0


@dataclass
class Sphere:
    """A sphere of ``radius`` metres around ``center`` (x, y, z)."""

    center: Point
    radius: float
    material: int
    item: int = -1


@dataclass
class Light:
    """A point light at ``position`` with RGB ``intensity`` (irradiance at 1 m, linear units)."""

    position: Point
    intensity: list[float]


@dataclass
class Window:
    """A window in a wall: centre ``center`` (x, y) on the wall line, unit ``inward`` normal
    (x, y) into the room, ``width``, and the glass from ``z0`` to ``z1`` (metres)."""

    center: Point
    inward: Point
    width: float
    z0: float
    z1: float


@dataclass
class Item:
    """A piece of furniture or an outdoor object: its ``kind``, its floor footprint (a convex
    polygon, or a circle when ``radius`` > 0) and ``occlusion`` in [0, 1], the strength of
    the contact shadow it casts on the floor."""

    kind: str
    footprint: list[Point]
    occlusion: float
    center: Point = field(default_factory=lambda: [0.0, 0.0])
    radius: float = 0.0
    height: float = 0.0


@dataclass
class Scene:
    """A synthetic scene in world coordinates (metres, z up, floor at z = 0).

    ``room`` is the CCW floor polygon of an indoor scene (empty outdoors) with walls up to
    ``ceiling``; ``camera`` is the panorama's centre; ``sun`` the unit direction to the sun;
    ``sky`` holds the outdoor sky's parameters.
    """

    kind: str
    seed: int
    camera: Point
    room: list[Point]
    ceiling: float
    room_shape: str
    materials: list[Material] = field(default_factory=list)
    prisms: list[Prism] = field(default_factory=list)
    spheres: list[Sphere] = field(default_factory=list)
    lights: list[Light] = field(default_factory=list)
    windows: list[Window] = field(default_factory=list)
    items: list[Item] = field(default_factory=list)
    floor_material: int = 0
    ceiling_material: int = 0
    wall_materials: list[int] = field(default_factory=list)
    sun: Point = field(default_factory=lambda: [0.0, 0.0, 1.0])
    sun_strength: float = 0.0
    ambient: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1])
    sky: dict[str, Any] = field(default_factory=dict)
    exposure: float = 1.0

    def to_dict(self) -> dict[str, Any]:
        """The scene as JSON-serialisable nested dicts and lists."""
        return dataclasses.asdict(self)

    def add_material(self, material: Material) -> int:
        """Append ``material`` and return its index."""
        self.materials.append(material)
        return len(self.materials) - 1


# --------------------------------------------------------------------------------------------
# 2D geometry helpers (numpy, float64)
# --------------------------------------------------------------------------------------------


def _r(x: float, digits: int = 6) -> float:
    return round(float(x), digits)


def _pts(points: np.ndarray) -> list[Point]:
    return [[_r(x), _r(y)] for x, y in np.asarray(points, dtype=np.float64)]


def inside_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of 2D ``points`` (..., 2) against a simple ``polygon`` (n, 2)."""
    points = np.asarray(points, dtype=np.float64)
    x, y = points[..., 0, None], points[..., 1, None]
    a, b = polygon, np.roll(polygon, -1, axis=0)
    crosses = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return np.sum(crosses & (x < x_at), axis=-1) % 2 == 1


def distance_to_segments(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance of 2D ``points`` (..., 2) to the closed polyline ``polygon`` (n, 2)."""
    p = np.asarray(points, dtype=np.float64)[..., None, :]
    a, b = polygon, np.roll(polygon, -1, axis=0)
    ab = b - a
    s = np.clip(np.sum((p - a) * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    return np.min(np.linalg.norm(p - (a + s[..., None] * ab), axis=-1), axis=-1)


def _convex_overlap(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    """Separating-axis test of two convex polygons grown by ``margin``."""
    lo_a, hi_a, lo_b, hi_b = a.min(axis=0), a.max(axis=0), b.min(axis=0), b.max(axis=0)
    if np.any(hi_a + margin < lo_b) or np.any(hi_b + margin < lo_a):
        return False
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([edges[:, 1], -edges[:, 0]], axis=1):
            n = np.array([nx, ny]) / math.hypot(nx, ny)
            pa, pb = a @ n, b @ n
            if pa.max() + margin < pb.min() or pb.max() + margin < pa.min():
                return False
    return True


def rectangle(center: np.ndarray, size: tuple[float, float], yaw: float) -> np.ndarray:
    """Corners (4, 2), CCW, of a ``size`` = (along, across) rectangle turned by ``yaw`` rad."""
    c, s = math.cos(yaw), math.sin(yaw)
    ex, ey = np.array([c, s]) * size[0] / 2, np.array([-s, c]) * size[1] / 2
    return np.array([center - ex - ey, center + ex - ey, center + ex + ey, center - ex + ey])


# --------------------------------------------------------------------------------------------
# Palettes (sRGB)
# --------------------------------------------------------------------------------------------

WALL_COLORS = [
    (0.93, 0.92, 0.89), (0.95, 0.94, 0.92), (0.90, 0.87, 0.80), (0.85, 0.86, 0.84),
    (0.80, 0.84, 0.86), (0.88, 0.82, 0.74), (0.78, 0.80, 0.72), (0.92, 0.88, 0.82),
    (0.70, 0.74, 0.78), (0.86, 0.78, 0.70), (0.96, 0.95, 0.93), (0.62, 0.66, 0.60),
]  # fmt: skip
WOOD_COLORS = [
    (0.78, 0.62, 0.44), (0.66, 0.48, 0.32), (0.52, 0.35, 0.22), (0.40, 0.26, 0.16),
    (0.84, 0.72, 0.56), (0.60, 0.50, 0.40), (0.30, 0.20, 0.14), (0.72, 0.56, 0.40),
]  # fmt: skip
TILE_COLORS = [
    (0.85, 0.84, 0.80), (0.70, 0.68, 0.64), (0.55, 0.54, 0.52), (0.78, 0.72, 0.64),
    (0.92, 0.92, 0.92), (0.40, 0.40, 0.42), (0.66, 0.58, 0.50),
]  # fmt: skip
FABRIC_COLORS = [
    (0.45, 0.47, 0.50), (0.30, 0.36, 0.48), (0.62, 0.58, 0.52), (0.35, 0.42, 0.34),
    (0.55, 0.30, 0.26), (0.80, 0.76, 0.70), (0.22, 0.22, 0.24), (0.68, 0.60, 0.42),
    (0.40, 0.30, 0.38), (0.26, 0.44, 0.50),
]  # fmt: skip
PAINT_COLORS = [
    (0.92, 0.92, 0.90), (0.15, 0.15, 0.16), (0.55, 0.56, 0.58), (0.80, 0.78, 0.74),
    (0.30, 0.40, 0.50), (0.70, 0.30, 0.25), (0.85, 0.75, 0.50), (0.40, 0.50, 0.42),
]  # fmt: skip


def _jitter(rng: np.random.Generator, color: tuple[float, ...], amount: float = 0.05) -> list:
    out = np.clip(np.asarray(color) * (1 + rng.uniform(-amount, amount, 3)), 0.0, 1.0)
    return [_r(c, 4) for c in out * rng.uniform(1 - amount, 1 + amount)]


def _pick(rng: np.random.Generator, palette: list, amount: float = 0.05) -> list[float]:
    return _jitter(rng, palette[int(rng.integers(len(palette)))], amount)


def _variant(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 1 << 30))


def material(rng: np.random.Generator, kind: str, **kw: Any) -> Material:
    """A random material of ``kind`` with colours from this module's palettes."""
    if kind == "planks":
        c = _pick(rng, WOOD_COLORS, 0.08)
        return Material(kind, [c, _jitter(rng, c, 0.2)], [128.0, 128.0], _variant(rng), 0, 0.35)
    if kind == "tiles":
        c = _pick(rng, TILE_COLORS)
        size = float(rng.choice([0.3, 0.4, 0.5, 0.6]))
        grout = _jitter(rng, np.asarray(c) * (0.85 if rng.random() < 0.6 else 0.6))
        ppm = 256.0 / (2 * size)
        return Material(kind, [c, grout], [ppm, ppm], _variant(rng), 0, 0.5)
    if kind == "carpet":
        c = _pick(rng, FABRIC_COLORS, 0.1)
        return Material(kind, [c, _jitter(rng, c, 0.15)], [256.0, 256.0], _variant(rng), 0, 0.0)
    if kind in ("paint", "ceiling"):
        c = _pick(rng, WALL_COLORS, 0.03) if kind == "paint" else _jitter(rng, (0.94, 0.94, 0.92))
        return Material("paint", [c, c], [64.0, 64.0], _variant(rng), 0, 0.05)
    if kind == "wallpaper":
        c = _pick(rng, WALL_COLORS, 0.05)
        c2 = _jitter(rng, np.asarray(c) * rng.uniform(0.75, 0.92), 0.05)
        return Material(kind, [c, c2], [128.0, 128.0], _variant(rng), 0, 0.0)
    if kind == "wood":
        c = _pick(rng, WOOD_COLORS, 0.08)
        return Material(kind, [c, _jitter(rng, c, 0.25)], [256.0, 256.0], _variant(rng), 0, 0.3)
    if kind == "fabric":
        c = _pick(rng, FABRIC_COLORS, 0.1)
        return Material(kind, [c, _jitter(rng, c, 0.1)], [256.0, 256.0], _variant(rng), 0, 0.0)
    if kind == "painted":
        c = _pick(rng, PAINT_COLORS, 0.05)
        return Material("paint", [c, c], [128.0, 128.0], _variant(rng), 0, 0.3)
    if kind == "metal":
        c = _jitter(rng, (0.6, 0.6, 0.62) if rng.random() < 0.6 else (0.2, 0.2, 0.21), 0.1)
        return Material(kind, [c, c], [256.0, 256.0], _variant(rng), 0, 0.7)
    if kind == "door":
        c = _pick(rng, WOOD_COLORS, 0.1) if rng.random() < 0.5 else _pick(rng, WALL_COLORS[:4])
        w, h = kw["size"]
        return Material(kind, [c, c], [256.0 / w, 256.0 / h], _variant(rng), 0, 0.2)
    if kind == "glass":
        w, h = kw["size"]
        bars = [int(rng.integers(1, 4)), int(rng.integers(1, 3))]
        frame = _jitter(rng, (0.95, 0.95, 0.95) if rng.random() < 0.7 else (0.3, 0.3, 0.3))
        return Material(
            kind, [frame, [float(b) for b in bars]], [256.0 / w, 256.0 / h], _variant(rng),
            float(kw.get("emission", 6.0)), 0.0,
        )  # fmt: skip
    if kind == "lamp":
        warm = rng.uniform(0.0, 1.0)
        c = [1.0, _r(0.92 - 0.1 * warm, 4), _r(0.85 - 0.25 * warm, 4)]
        return Material(kind, [c, c], [128.0, 128.0], 0, float(kw.get("emission", 8.0)), 0.0)
    if kind == "books":
        return Material(kind, [[0.5, 0.5, 0.5]] * 2, [200.0, 200.0], _variant(rng), 0, 0.1)
    if kind == "radiator":
        return Material(kind, [_jitter(rng, (0.93, 0.93, 0.91))] * 2, [40.0, 256.0], 0, 0, 0.3)
    if kind == "grass":
        c = _jitter(rng, (0.32, 0.42, 0.18), 0.12)
        return Material(kind, [c, _jitter(rng, (0.45, 0.45, 0.25), 0.1)], [64.0, 64.0],
                        _variant(rng))  # fmt: skip
    if kind == "asphalt":
        c = _jitter(rng, (0.30, 0.30, 0.31), 0.1)
        return Material(kind, [c, c], [64.0, 64.0], _variant(rng), 0, 0.1)
    if kind == "pavement":
        c = _pick(rng, TILE_COLORS)
        return Material("tiles", [c, _jitter(rng, (0.35, 0.35, 0.33))], [128.0, 128.0],
                        _variant(rng), 0, 0.05)  # fmt: skip
    if kind == "facade":
        wall = _pick(rng, WALL_COLORS + WOOD_COLORS[:2] + TILE_COLORS[1:3], 0.08)
        glass = _jitter(rng, (0.25, 0.30, 0.36), 0.15)
        bay, storey = kw["bay"], kw["storey"]
        return Material(kind, [wall, glass], [256.0 / bay, 256.0 / storey], _variant(rng), 0, 0.1)
    if kind == "bark":
        return Material(kind, [_jitter(rng, (0.30, 0.24, 0.18), 0.15)] * 2, [128.0, 128.0],
                        _variant(rng))  # fmt: skip
    if kind == "leaves":
        c = _jitter(rng, (0.20, 0.34, 0.12), 0.2)
        return Material(kind, [c, _jitter(rng, c, 0.3)], [64.0, 64.0], _variant(rng))
    if kind == "concrete":
        c = _jitter(rng, (0.60, 0.59, 0.56), 0.1)
        return Material(kind, [c, c], [64.0, 64.0], _variant(rng), 0, 0.0)
    if kind == "plain":
        return Material("paint", [list(kw["color"])] * 2, [64.0, 64.0], _variant(rng), 0,
                        float(kw.get("gloss", 0.2)))  # fmt: skip
    raise ValueError(f"unknown material kind {kind!r}")


# --------------------------------------------------------------------------------------------
# Builders
# --------------------------------------------------------------------------------------------


class _Builder:
    """Adds prisms and items to a scene, keeping track of the occupied floor area."""

    def __init__(self, scene: Scene, rng: np.random.Generator) -> None:
        self.scene, self.rng = scene, rng
        self.obstacles: list[np.ndarray] = []
        self._shared: dict[str, int] = {}

    def mat(self, kind: str, **kw: Any) -> int:
        return self.scene.add_material(material(self.rng, kind, **kw))

    def shared(self, kind: str) -> int:
        """One material of ``kind`` per scene (door knobs, lamp cords, legs...)."""
        if kind not in self._shared:
            self._shared[kind] = self.mat(kind)
        return self._shared[kind]

    def item(self, kind: str, footprint: np.ndarray, occlusion: float, height: float) -> int:
        self.scene.items.append(Item(kind, _pts(footprint), _r(occlusion, 3), height=_r(height)))
        return len(self.scene.items) - 1

    def box(
        self, corners: np.ndarray, z0: float, z1: float, mat: int, cap: int | None = None,
        item: int = -1,
    ) -> None:  # fmt: skip
        self.scene.prisms.append(
            Prism(_pts(corners), _r(z0), _r(z1), mat, mat if cap is None else cap, item)
        )

    def cylinder(
        self, center: np.ndarray, radius: float, z0: float, z1: float, mat: int,
        cap: int | None = None, item: int = -1,
    ) -> None:  # fmt: skip
        self.scene.prisms.append(
            Prism([], _r(z0), _r(z1), mat, mat if cap is None else cap, item,
                  [_r(center[0]), _r(center[1])], _r(radius))
        )  # fmt: skip

    def sphere(self, center: list[float], radius: float, mat: int, item: int = -1) -> None:
        self.scene.spheres.append(Sphere([_r(c) for c in center], _r(radius), mat, item))


# ------------------------------- indoor -------------------------------


def _room_polygon(rng: np.random.Generator) -> tuple[np.ndarray, str]:
    w, d = rng.uniform(3.0, 8.0), rng.uniform(2.8, 6.5)
    shape = str(rng.choice(["box", "box", "L", "alcove", "chamfer", "trapezoid"]))
    if shape == "L":
        a, b = w * rng.uniform(0.3, 0.55), d * rng.uniform(0.3, 0.55)
        poly = [(0, 0), (w, 0), (w, d - b), (w - a, d - b), (w - a, d), (0, d)]
    elif shape == "alcove":
        x0 = rng.uniform(0.3, w - 2.0)
        x1 = rng.uniform(x0 + 1.2, min(w - 0.3, x0 + 3.0))
        e = rng.uniform(0.8, 2.0)
        poly = [(0, 0), (w, 0), (w, d), (x1, d), (x1, d + e), (x0, d + e), (x0, d), (0, d)]
    elif shape == "chamfer":
        c1, c2 = rng.uniform(0.6, min(w, d) * 0.45, 2)
        poly = [(0, 0), (w, 0), (w, d - c1), (w - c2, d), (0, d)]
        if rng.random() < 0.5:
            poly = [(c2, 0), *poly[1:], (0, c1)]
    elif shape == "trapezoid":
        k = rng.uniform(-0.3, 0.3) * d
        poly = [(0, 0), (w, 0), (w + k, d), (0, d)]
    else:
        poly = [(0, 0), (w, 0), (w, d), (0, d)]
    poly = np.array(poly, dtype=np.float64)
    yaw = rng.uniform(-math.pi, math.pi)
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    return (poly - poly.mean(axis=0)) @ rot.T, shape


def _walls(poly: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """(start, unit direction, inward normal, length) of each wall of a CCW polygon."""
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        length = float(np.linalg.norm(b - a))
        e = (b - a) / length
        out.append((a, e, np.array([-e[1], e[0]]), length))
    return out


class _Indoor(_Builder):
    def __init__(self, scene: Scene, rng: np.random.Generator, poly: np.ndarray) -> None:
        super().__init__(scene, rng)
        self.poly = poly
        self.walls = _walls(poly)
        self.cam = np.array(scene.camera[:2])
        # per wall: (s0, s1, z_bottom, z_top) of each door and window
        self.openings: list[list[tuple[float, float, float, float]]] = [[] for _ in self.walls]

    def fits(self, corners: np.ndarray, margin: float = 0.02, keep_camera: float = 0.45) -> bool:
        if not np.all(inside_polygon(corners, self.poly)):
            return False
        if np.any(inside_polygon(self.poly, corners)):
            return False
        if np.any(distance_to_segments(corners, self.poly) < 0.005):
            return False
        if inside_polygon(self.cam, corners) or (
            distance_to_segments(self.cam, corners) < keep_camera
        ):
            return False
        return not any(_convex_overlap(corners, o, margin) for o in self.obstacles)

    def wall_frame(self, wall: int, s: float, width: float, depth: float, gap: float = 0.02):
        a, e, n, _ = self.walls[wall]
        p0 = a + e * s + n * gap
        return np.array([p0, p0 + e * width, p0 + e * width + n * depth, p0 + n * depth])

    # --- openings -------------------------------------------------------------------------

    def door(self, wall: int) -> bool:
        a, e, n, length = self.walls[wall]
        width, height = self.rng.uniform(0.78, 0.95), self.rng.uniform(1.98, 2.15)
        if length < width + 0.4:
            return False
        s = self.rng.uniform(0.15, length - width - 0.15)
        if any(s < o[1] + 0.3 and o[0] < s + width + 0.3 for o in self.openings[wall]):
            return False
        self.openings[wall].append((s - 0.08, s + width + 0.08, 0.0, height + 0.08))
        leaf = self.mat("door", size=(width, height))
        frame = self.mat("painted") if self.rng.random() < 0.7 else leaf
        it = self.item("door", self.wall_frame(wall, s, width, 0.9, 0.0), 0.0, height)
        self.box(self.wall_frame(wall, s, width, 0.025, 0.0), 0.0, height, leaf, frame, it)
        for s0 in (s - 0.07, s + width):  # jambs
            self.box(self.wall_frame(wall, s0, 0.07, 0.035, 0.0), 0.0, height + 0.07, frame)
        self.box(self.wall_frame(wall, s, width, 0.035, 0.0), height, height + 0.07, frame)
        knob = a + e * (s + width - 0.07) + n * 0.06
        self.cylinder(knob, 0.025, 0.98, 1.03, self.shared("metal"))
        self.obstacles.append(self.wall_frame(wall, s - 0.1, width + 0.2, 0.9, 0.0))
        return True

    def window(self, wall: int) -> bool:
        a, e, n, length = self.walls[wall]
        ceiling = self.scene.ceiling
        if length < 1.3:
            return False
        width = self.rng.uniform(0.7, min(2.6, length - 0.5))
        z0 = self.rng.uniform(0.3, 1.0)
        z1 = min(ceiling - self.rng.uniform(0.15, 0.5), z0 + self.rng.uniform(1.0, 2.2))
        s = self.rng.uniform(0.2, length - width - 0.2)
        if any(s < o[1] + 0.2 and o[0] < s + width + 0.2 for o in self.openings[wall]):
            return False
        self.openings[wall].append((s - 0.06, s + width + 0.06, z0 - 0.06, z1 + 0.06))
        glass = self.mat("glass", size=(width, z1 - z0), emission=self.scene.sky["window"])
        frame = self.scene.materials[glass].colors[0]
        fmat = self.mat("plain", color=frame, gloss=0.3)
        self.box(self.wall_frame(wall, s, width, 0.01, 0.0), z0, z1, glass, fmat)
        for s0 in (s - 0.06, s + width):
            self.box(self.wall_frame(wall, s0, 0.06, 0.04, 0.0), z0 - 0.06, z1 + 0.06, fmat)
        self.box(self.wall_frame(wall, s - 0.06, width + 0.12, 0.04, 0.0), z1, z1 + 0.06, fmat)
        sill = self.shared("painted")
        self.box(self.wall_frame(wall, s - 0.1, width + 0.2, 0.16, 0.0), z0 - 0.05, z0, sill)
        center = a + e * (s + width / 2)
        self.scene.windows.append(Window(_pts([center])[0], _pts([n])[0], _r(width), z0, z1))
        if z0 > 0.45 and self.rng.random() < 0.5:  # radiator under the window
            rw = min(width, self.rng.uniform(0.6, 1.4))
            corners = self.wall_frame(wall, s + (width - rw) / 2, rw, 0.1, 0.05)
            rad = self.mat("radiator")
            self.box(corners, 0.12, min(z0 - 0.1, 0.75), rad, rad, self.item("r", corners, 0, 0))
        self.obstacles.append(self.wall_frame(wall, s, width, 0.25, 0.0))
        return True

    # --- furniture ------------------------------------------------------------------------

    def against_wall(self, width: float, depth: float, height: float) -> tuple | None:
        lengths = np.array([w[3] for w in self.walls])
        for _ in range(12):
            wall = int(self.rng.choice(len(self.walls), p=lengths / lengths.sum()))
            length = self.walls[wall][3]
            if length < width + 0.1:
                continue
            s = self.rng.uniform(0.03, length - width - 0.03)
            corners = self.wall_frame(wall, s, width, depth)
            if self.fits(corners):
                return corners, wall
        return None

    def free_spot(self, width: float, depth: float, align: bool = True) -> np.ndarray | None:
        lo, hi = self.poly.min(axis=0), self.poly.max(axis=0)
        base = math.atan2(self.walls[0][1][1], self.walls[0][1][0])
        for _ in range(12):
            center = self.rng.uniform(lo, hi)
            yaw = base + (self.rng.integers(4) * math.pi / 2 if align else self.rng.uniform(0, 6.3))
            corners = rectangle(center, (width, depth), yaw)
            if self.fits(corners, margin=0.25):
                return corners
        return None

    def add_obstacle(self, corners: np.ndarray) -> None:
        self.obstacles.append(corners)


def _frame(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Origin, unit 'along' and 'across' axes and sizes of a rectangle given by 4 corners."""
    along, across = corners[1] - corners[0], corners[3] - corners[0]
    w, d = float(np.linalg.norm(along)), float(np.linalg.norm(across))
    return corners[0], along / w, across / d, w, d


def _sub(corners: np.ndarray, s0: float, s1: float, t0: float, t1: float) -> np.ndarray:
    """Sub-rectangle [s0, s1] x [t0, t1] (fractions) of a rectangle given by 4 corners."""
    o, e, n, w, d = _frame(corners)
    a, b = e * w, n * d
    return np.array([o + a * s0 + b * t0, o + a * s1 + b * t0, o + a * s1 + b * t1,
                     o + a * s0 + b * t1])  # fmt: skip


def _legs(b: _Indoor, corners: np.ndarray, size: float, z1: float, mat: int, item: int) -> None:
    *_, w, d = _frame(corners)
    fs, fd = size / w, size / d
    for s0, t0 in ((0.02, 0.02), (0.98 - fs, 0.02), (0.02, 0.98 - fd), (0.98 - fs, 0.98 - fd)):
        b.box(_sub(corners, s0, s0 + fs, t0, t0 + fd), 0.0, z1, mat, item=item)


def _furnish(b: _Indoor) -> None:
    rng = b.rng
    wood = b.mat("wood")
    wood2 = b.mat("wood")
    painted = b.mat("painted")
    fabric = b.mat("fabric")
    metal = b.shared("metal")
    wanted = list(rng.permutation(["shelf", "cabinet", "sofa", "bed", "wardrobe", "desk", "tv"]))
    wanted = wanted[: int(rng.integers(3, 7))] + list(rng.choice(["cabinet", "shelf"], 2))
    for kind in wanted:
        if kind == "shelf":
            w, d, h = rng.uniform(0.6, 1.6), rng.uniform(0.28, 0.4), rng.uniform(1.0, 2.2)
        elif kind == "cabinet":
            w, d, h = rng.uniform(0.6, 1.8), rng.uniform(0.4, 0.6), rng.uniform(0.5, 0.95)
        elif kind == "sofa":
            w, d, h = rng.uniform(1.5, 2.4), rng.uniform(0.8, 1.0), 0.85
        elif kind == "bed":
            w, d, h = rng.uniform(1.0, 1.8), rng.uniform(1.9, 2.1), 0.55
        elif kind == "wardrobe":
            w, d, h = rng.uniform(0.9, 2.0), rng.uniform(0.55, 0.65), rng.uniform(1.8, 2.3)
        elif kind == "desk":
            w, d, h = rng.uniform(1.0, 1.6), rng.uniform(0.55, 0.8), 0.75
        else:
            w, d, h = rng.uniform(1.0, 1.8), rng.uniform(0.35, 0.5), rng.uniform(0.4, 0.6)
        h = min(h, b.scene.ceiling - 0.1)
        spot = b.against_wall(w, d, h)
        if spot is None:
            continue
        corners, _ = spot
        b.add_obstacle(corners)
        item = b.item(kind, corners, 0.55 if kind != "desk" else 0.35, h)
        body = [wood, wood2, painted][int(rng.integers(3))]
        if kind == "shelf":
            thick = 0.025
            b.box(_sub(corners, 0, 1, 0, 0.06), 0, h, body, item=item)
            for s0 in (0.0, 1 - thick / w):
                b.box(_sub(corners, s0, s0 + thick / w, 0.06, 1), 0, h, body, item=item)
            n_boards = max(2, int(h / rng.uniform(0.3, 0.4)))
            books = b.mat("books")
            for k in range(n_boards + 1):
                z = 0.05 + k * (h - 0.08) / n_boards
                b.box(_sub(corners, thick / w, 1 - thick / w, 0.06, 1), z, z + thick, body,
                      item=item)  # fmt: skip
                if k < n_boards and rng.random() < 0.8:
                    s = thick / w
                    while s < 1 - thick / w - 0.05:
                        bw = rng.uniform(0.08, 0.4) / w
                        if rng.random() < 0.75:
                            top = z + thick + rng.uniform(0.15, 0.28)
                            top = min(top, z + (h - 0.08) / n_boards - 0.01)
                            t1 = rng.uniform(0.6, 0.95)
                            s1 = min(s + bw, 1 - thick / w)
                            b.box(_sub(corners, s, s1, 0.08, t1), z + thick, top, books,
                                  item=item)  # fmt: skip
                        s += bw + rng.uniform(0.0, 0.1) / w
        elif kind in ("cabinet", "wardrobe", "tv"):
            top = b.mat("wood") if rng.random() < 0.5 else body
            b.box(_sub(corners, 0, 1, 0, 1), 0.02, h - 0.03, body, top, item)
            b.box(_sub(corners, 0.03, 0.97, 0.03, 0.97), 0.0, 0.02, metal, item=item)
            b.box(_sub(corners, -0.01, 1.01, -0.02, 1.02), h - 0.03, h, top, item=item)
            if kind == "tv":
                screen = b.mat("plain", color=(0.03, 0.03, 0.035), gloss=0.9)
                tw = rng.uniform(0.8, min(1.6, w))
                f = (1 - tw / w) / 2
                b.box(_sub(corners, f, 1 - f, 0.1, 0.14), h + 0.08, h + 0.08 + tw * 0.58, screen,
                      item=item)  # fmt: skip
                b.box(_sub(corners, 0.45, 0.55, 0.1, 0.4), h, h + 0.1, screen, item=item)
        elif kind == "sofa":
            b.box(_sub(corners, 0, 1, 0, 1), 0.08, 0.42, fabric, item=item)
            b.box(_sub(corners, 0.1, 0.9, 0.1, 0.9), 0.0, 0.08, metal, item=item)
            b.box(_sub(corners, 0, 1, 0, 0.25), 0.42, h, fabric, item=item)
            for s0 in (0.0, 1 - 0.16 / w):
                b.box(_sub(corners, s0, s0 + 0.16 / w, 0.25, 1), 0.42, 0.62, fabric, item=item)
            cushion = b.mat("fabric")
            for k in range(int(rng.integers(0, 3))):
                s0 = 0.12 + k * 0.4
                if s0 + 0.25 < 0.88:
                    b.box(_sub(corners, s0, s0 + 0.25, 0.25, 0.38), 0.42, 0.8, cushion, item=item)
        elif kind == "bed":
            b.box(_sub(corners, 0, 1, 0, 1), 0.0, 0.3, body, item=item)
            sheet = b.mat("fabric")
            b.box(_sub(corners, 0.02, 0.98, 0.03, 0.98), 0.3, 0.52, sheet, item=item)
            b.box(_sub(corners, 0, 1, 0, 0.04), 0.0, rng.uniform(0.8, 1.2), body, item=item)
            pillow = b.mat("plain", color=_jitter(rng, (0.92, 0.92, 0.9)))
            b.box(_sub(corners, 0.1, 0.9, 0.06, 0.2), 0.52, 0.64, pillow, item=item)
            cover = b.mat("fabric")
            b.box(_sub(corners, -0.01, 1.01, 0.45, 0.99), 0.45, 0.55, cover, item=item)
        else:  # desk
            b.box(_sub(corners, 0, 1, 0, 1), h - 0.04, h, body, item=item)
            _legs(b, corners, 0.05, h - 0.04, metal if rng.random() < 0.5 else body, item)
            drawer = _sub(corners, 0.6, 0.98, 0.02, 0.95)
            b.box(drawer, 0.05, h - 0.05, body, item=item)
    # free-standing: a table with chairs, a round table, a rug, plants, a floor lamp
    if rng.random() < 0.7:
        w, d = rng.uniform(0.8, 1.8), rng.uniform(0.7, 1.0)
        corners = b.free_spot(w + 1.0, d + 1.0)
        if corners is not None:
            b.add_obstacle(corners)
            top = _sub(corners, 0.5 / (w + 1), 1 - 0.5 / (w + 1), 0.5 / (d + 1), 1 - 0.5 / (d + 1))
            item = b.item("table", top, 0.45, 0.75)
            tmat = [wood, wood2, painted][int(rng.integers(3))]
            b.box(top, 0.72, 0.76, tmat, item=item)
            _legs(b, top, 0.05, 0.72, tmat if rng.random() < 0.6 else metal, item)
            cmat = [wood, painted, fabric, metal][int(rng.integers(4))]
            o, e, n, tw, td = _frame(top)
            for k in range(int(rng.integers(0, 5))):
                side = k % 2
                centre = (
                    o + e * tw * rng.uniform(0.3, 0.7) + n * (-0.28 if side == 0 else td + 0.28)
                )
                facing = math.atan2(e[1], e[0])
                seat = rectangle(centre, (0.44, 0.44), facing)
                citem = b.item("chair", seat, 0.3, 0.9)
                b.box(seat, 0.43, 0.47, cmat, item=citem)
                _legs(b, seat, 0.035, 0.43, cmat if rng.random() < 0.5 else metal, citem)
                back = _sub(seat, 0, 1, 0, 0.08) if side == 0 else _sub(seat, 0, 1, 0.92, 1)
                b.box(back, 0.47, 0.9, cmat, item=citem)
    if rng.random() < 0.6:
        w, d = rng.uniform(1.4, 3.0), rng.uniform(1.0, 2.2)
        lo, hi = b.poly.min(axis=0), b.poly.max(axis=0)
        base = math.atan2(b.walls[0][1][1], b.walls[0][1][0])
        for _ in range(8):
            corners = rectangle(rng.uniform(lo, hi), (w, d), base)
            ok = np.all(inside_polygon(corners, b.poly))
            if ok and np.all(distance_to_segments(corners, b.poly) > 0.15):
                rug = b.mat("carpet")
                b.scene.materials[rug].kind = "rug"
                b.box(corners, 0.0, 0.012, rug, item=b.item("rug", corners, 0.0, 0.012))
                break
    for _ in range(int(rng.integers(0, 3))):
        r = rng.uniform(0.12, 0.22)
        spot = b.free_spot(2 * r + 0.1, 2 * r + 0.1) if rng.random() < 0.4 else None
        spot = spot if spot is not None else b.against_wall(2 * r + 0.1, 2 * r + 0.1, 1.0)
        if spot is None:
            continue
        corners = spot[0] if isinstance(spot, tuple) else spot
        b.add_obstacle(corners)
        c = corners.mean(axis=0)
        item = b.item("plant", corners, 0.4, 1.0)
        pot = b.mat("plain", color=_pick(rng, PAINT_COLORS + TILE_COLORS))
        ph = rng.uniform(0.25, 0.45)
        b.cylinder(c, r, 0.0, ph, pot, item=item)
        leaves = b.mat("leaves")
        fr = r * rng.uniform(1.3, 2.2)
        b.sphere([c[0], c[1], ph + fr * 0.8], fr, leaves, item)
        if rng.random() < 0.5:
            b.sphere([c[0] + 0.1, c[1] - 0.05, ph + fr * 1.6], fr * 0.7, leaves, item)
    if rng.random() < 0.5:
        spot = b.against_wall(0.35, 0.35, 1.6)
        if spot is not None:
            corners = spot[0]
            b.add_obstacle(corners)
            c = corners.mean(axis=0)
            item = b.item("lamp", corners, 0.3, 1.6)
            b.cylinder(c, 0.15, 0.0, 0.03, metal, item=item)
            b.cylinder(c, 0.015, 0.03, 1.4, metal, item=item)
            shade = b.mat("lamp", emission=1.5)
            b.cylinder(c, 0.17, 1.4, 1.65, shade, item=item)
            b.scene.lights.append(Light(_pts([c])[0] + [1.3], [0.8, 0.7, 0.55]))


def random_indoor(rng: np.random.Generator, seed: int) -> Scene:
    """A random furnished room: walls, floor, ceiling, doors, windows, lights and furniture."""
    poly, shape = _room_polygon(rng)
    ceiling = float(rng.uniform(2.3, 4.0))
    day = float(rng.uniform(0.0, 1.0))  # 0 = night (lamps only), 1 = bright day
    sun_el, sun_az = rng.uniform(0.2, 0.9), rng.uniform(-math.pi, math.pi)
    sun = [math.cos(sun_el) * math.cos(sun_az), math.cos(sun_el) * math.sin(sun_az)]
    scene = Scene(
        kind="indoor", seed=seed, camera=[0.0, 0.0, 0.0], room=_pts(poly), ceiling=_r(ceiling),
        room_shape=shape, sun=[_r(sun[0]), _r(sun[1]), _r(math.sin(sun_el))],
        sun_strength=_r(rng.uniform(4.0, 12.0) * (day > 0.35) * (rng.random() < 0.75), 3),
        sky={"window": _r(0.4 + 14.0 * day**1.5, 3), "day": _r(day, 3)},
    )  # fmt: skip
    # camera anywhere inside, away from the walls
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    for _ in range(200):
        cam = rng.uniform(lo, hi)
        if inside_polygon(cam, poly) and distance_to_segments(cam, poly) > 0.55:
            break
    else:  # the centroid of a convex part always works for these shapes
        cam = poly.mean(axis=0)
    scene.camera = [_r(cam[0]), _r(cam[1]), _r(rng.uniform(1.0, 1.8))]
    b = _Indoor(scene, rng, poly)
    floor_kind = str(rng.choice(["planks", "planks", "planks", "tiles", "tiles", "carpet"]))
    scene.floor_material = b.mat(floor_kind)
    scene.ceiling_material = b.mat("ceiling")
    main_wall = b.mat("wallpaper" if rng.random() < 0.25 else "paint")
    accent = b.mat("paint") if rng.random() < 0.3 else main_wall
    scene.wall_materials = [main_wall] * len(b.walls)
    scene.wall_materials[int(rng.integers(len(b.walls)))] = accent
    # doors and windows
    order = rng.permutation(len(b.walls))
    for wall in order[: int(rng.integers(1, 3))]:
        b.door(int(wall))
    for wall in rng.permutation(len(b.walls))[: int(rng.integers(1, 4))]:
        for _ in range(int(rng.integers(1, 3))):
            b.window(int(wall))
    # baseboards, split around doors
    base_mat = b.mat("painted") if rng.random() < 0.7 else b.mat("wood")
    base_h, base_d = rng.uniform(0.06, 0.12), rng.uniform(0.01, 0.02)
    for k, (_, _, _, length) in enumerate(b.walls):
        cuts = sorted((o[0], o[1]) for o in b.openings[k] if o[2] < base_h)
        s = 0.0
        for c0, c1 in [*cuts, (length, length)]:
            if c0 - s > 0.05:
                b.box(b.wall_frame(k, s, c0 - s, base_d, 0.0), 0.0, base_h, base_mat)
            s = max(s, c1)
    # ceiling lights
    lamp_power = rng.uniform(2.0, 6.0) * (1.6 - day)
    n_lamps = int(rng.integers(1, 4))
    fixture = b.shared("ceiling")
    for _ in range(30):
        if len(scene.lights) >= n_lamps:
            break
        c = rng.uniform(lo, hi)
        if not inside_polygon(c, poly) or distance_to_segments(c, poly) < 0.6:
            continue
        warm = material(rng, "lamp", emission=3.0 + 3.0 * lamp_power)
        lm = scene.add_material(warm)
        style = rng.random()
        if style < 0.45:
            r = rng.uniform(0.12, 0.3)
            b.cylinder(c, r, ceiling - rng.uniform(0.04, 0.12), ceiling, fixture, lm)
            z = ceiling - 0.15
        elif style < 0.75:
            size = (rng.uniform(0.3, 1.2), rng.uniform(0.3, 0.6))
            base = math.atan2(b.walls[0][1][1], b.walls[0][1][0])
            b.box(rectangle(c, size, base), ceiling - 0.03, ceiling, fixture, lm)
            z = ceiling - 0.15
        else:  # pendant
            drop = rng.uniform(0.5, min(1.0, ceiling - 2.0)) if ceiling > 2.5 else 0.3
            r = rng.uniform(0.12, 0.25)
            shade = b.mat("painted")
            b.cylinder(c, 0.006, ceiling - drop, ceiling, b.shared("metal"))
            b.cylinder(c, r, ceiling - drop - 0.2, ceiling - drop, shade, lm)
            z = ceiling - drop - 0.3
        color = scene.materials[lm].colors[0]
        scene.lights.append(Light([_r(c[0]), _r(c[1]), _r(z)],
                                  [_r(lamp_power * ch, 4) for ch in color]))  # fmt: skip
    _furnish(b)
    scene.ambient = [_r(0.05 + 0.1 * day, 4)] * 3
    scene.exposure = _r(rng.uniform(0.8, 1.25), 3)
    return scene


# ------------------------------- outdoor -------------------------------


def random_outdoor(rng: np.random.Generator, seed: int) -> Scene:
    """A random street or park: textured ground, buildings, trees, poles, cars, sky and sun."""
    sun_el, sun_az = rng.uniform(0.12, 1.2), rng.uniform(-math.pi, math.pi)
    scene = Scene(
        kind="outdoor", seed=seed, camera=[0.0, 0.0, _r(rng.uniform(1.4, 2.0))], room=[],
        ceiling=0.0, room_shape="outdoor",
        sun=[_r(math.cos(sun_el) * math.cos(sun_az)), _r(math.cos(sun_el) * math.sin(sun_az)),
             _r(math.sin(sun_el))],
        sun_strength=_r(rng.uniform(2.0, 4.0) * (rng.random() < 0.8), 3),
        sky={"cloud": _r(rng.uniform(0.1, 0.8), 3), "haze": _r(rng.uniform(0.0, 1.0), 3),
             "cloud_seed": _variant(rng)},
    )  # fmt: skip
    b = _Builder(scene, rng)
    obstacles: list[np.ndarray] = []
    cam = np.zeros(2)
    scene.floor_material = b.mat("grass" if rng.random() < 0.5 else "pavement")
    scene.ceiling_material = scene.floor_material
    street = rng.random() < 0.7
    road_yaw = rng.uniform(0, math.pi)
    if street:  # a road with kerbs next to the camera
        road_w = rng.uniform(5.0, 10.0)
        off = rng.uniform(2.0, 6.0) * rng.choice([-1, 1])
        n = np.array([-math.sin(road_yaw), math.cos(road_yaw)])
        road = rectangle(n * off, (400.0, road_w), road_yaw)
        b.box(road, 0.0, 0.02, b.mat("asphalt"))
        kerb = b.mat("concrete")
        for side in (-1, 1):
            b.box(rectangle(n * (off + side * (road_w / 2 + 0.1)), (400.0, 0.2), road_yaw),
                  0.0, 0.12, kerb)  # fmt: skip
        obstacles.append(rectangle(n * off, (400.0, road_w + 0.6), road_yaw))
        for _ in range(int(rng.integers(0, 5))):
            along = rng.uniform(-30, 30)
            lane = off + rng.uniform(-0.3, 0.3) * road_w
            c = np.array([math.cos(road_yaw), math.sin(road_yaw)]) * along + n * lane
            if np.linalg.norm(c) < 3.0:
                continue
            paint = b.mat("plain", color=_pick(rng, PAINT_COLORS, 0.1), gloss=0.8)
            body = rectangle(c, (rng.uniform(3.8, 4.8), 1.8), road_yaw)
            item = b.item("car", body, 0.6, 1.45)
            b.box(body, 0.3, 0.95, paint, item=item)
            cabin = b.mat("plain", color=(0.08, 0.09, 0.1), gloss=0.9)
            b.box(_sub(body, 0.25, 0.75, 0.06, 0.94), 0.95, 1.45, cabin, paint, item)
            for s in (0.12, 0.72):
                b.box(_sub(body, s, s + 0.16, 0.02, 0.98), 0.0, 0.3, b.mat("plain",
                      color=(0.05, 0.05, 0.05)), item=item)  # fmt: skip
    n_buildings = int(rng.integers(3, 12))
    for _ in range(n_buildings * 3):
        if sum(1 for it in scene.items if it.kind == "building") >= n_buildings:
            break
        dist = rng.uniform(8.0, 60.0)
        ang = rng.uniform(-math.pi, math.pi)
        c = np.array([math.cos(ang), math.sin(ang)]) * dist
        size = (rng.uniform(6, 30), rng.uniform(6, 20))
        corners = rectangle(c, size, road_yaw + rng.choice([0, math.pi / 2]) + rng.normal(0, 0.1))
        if inside_polygon(cam, corners) or distance_to_segments(cam, corners) < 5.0:
            continue
        if any(_convex_overlap(corners, o, 1.0) for o in obstacles):
            continue
        obstacles.append(corners)
        storey = rng.uniform(2.8, 3.6)
        height = storey * int(rng.integers(1, 9)) + rng.uniform(0.3, 1.0)
        facade = b.mat("facade", bay=rng.uniform(2.0, 4.0), storey=storey)
        roof = b.mat("concrete")
        item = b.item("building", corners, 0.5, height)
        b.box(corners, 0.0, height, facade, roof, item)
        if rng.random() < 0.5:
            b.box(_sub(corners, -0.01, 1.01, -0.01, 1.01), height, height + 0.5, roof, item=item)
    for _ in range(int(rng.integers(2, 16))):
        dist = rng.uniform(3.0, 35.0)
        ang = rng.uniform(-math.pi, math.pi)
        c = np.array([math.cos(ang), math.sin(ang)]) * dist
        r = rng.uniform(0.12, 0.3)
        fr = rng.uniform(1.2, 3.0)
        box = rectangle(c, (2 * fr, 2 * fr), 0.0)
        if any(_convex_overlap(box, o, 0.5) for o in obstacles) or dist < fr + 1.5:
            continue
        obstacles.append(box)
        trunk_h = rng.uniform(1.8, 3.5)
        item = b.item("tree", rectangle(c, (2 * r, 2 * r), 0.0), 0.6, trunk_h + fr)
        scene.items[item].radius, scene.items[item].center = fr, [_r(c[0]), _r(c[1])]
        b.cylinder(c, r, 0.0, trunk_h + fr * 0.5, b.mat("bark"), item=item)
        leaves = b.mat("leaves")
        b.sphere([c[0], c[1], trunk_h + fr * 0.8], fr, leaves, item)
        for _ in range(int(rng.integers(0, 3))):
            off = rng.normal(0, fr * 0.4, 3)
            b.sphere([c[0] + off[0], c[1] + off[1], trunk_h + fr + abs(off[2])], fr * 0.7, leaves,
                     item)  # fmt: skip
    metal = b.mat("metal")
    for _ in range(int(rng.integers(0, 8))):
        c = rng.uniform(-25, 25, 2)
        if np.linalg.norm(c) < 1.5 or any(inside_polygon(c, o) for o in obstacles):
            continue
        h = rng.uniform(3.0, 8.0)
        b.cylinder(c, rng.uniform(0.05, 0.12), 0.0, h, metal)
        b.box(rectangle(c, (0.6, 0.25), rng.uniform(0, 3)), h, h + 0.15, metal)
    scene.ambient = [0.36, 0.41, 0.48]
    scene.exposure = _r(rng.uniform(0.8, 1.2), 3)
    return scene
