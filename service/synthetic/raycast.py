"""Closed-form, vectorised ray casting of a ``Scene`` on an equirectangular grid.

The ray of pixel (row r, column u) starts at the camera and has the direction of the rotation
core (``service.geometry.sphere``): ``d = cos(phi_r) * h(lam_u) + sin(phi_r) * z`` with
``h(lam) = lonlat_to_direction(lam, 0)`` horizontal and ``lonlat_to_direction(0, phi)`` giving
``(cos phi, 0, sin phi)``. Rays are parametrised by their *horizontal* distance ``s``: the point
is ``camera + s * (h_x, h_y, tan phi)``. A vertical wall or prism side is then hit at an ``s``
that depends on the column only (a 2D ray/segment or ray/circle test per column), a horizontal
plane at an ``s`` that depends on the row only, and a pixel combines the two with a min/max.
Depth, the distance along the ray, is ``s / cos(phi)``.

Precision: every per-column and per-row quantity is computed in float64 and rounded once to
float32; a pixel's ``s`` is a max/min of such values (exact), and depth = s * (1/cos phi) adds
two more roundings, so the relative error is below 3 * 2**-24 (< 2e-6 m at 10 m, < 1e-4 m
up to 500 m), inside the 1e-4 m bar. Spheres are solved per pixel in float64.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from service.geometry.sphere import direction_to_lonlat, latitudes, longitudes, lonlat_to_direction
from service.synthetic.scene import Scene

# surface groups
FLOOR, CEILING, WALL, SIDE, TOP, BOTTOM, SPHERE, SKY = range(8)
# surface shapes: how normals and (u, v) are computed
PLANAR, CYLINDER, BALL = 0, 1, 2


@dataclass
class Surfaces:
    """One row per surface: unit ``normal`` (planar surfaces), texture coordinates
    ``u = u_coef . (x, y, z, 1)`` and ``v = v_coef . (x, y, z, 1)`` in metres, ``material``
    index, ``group`` (FLOOR .. SKY), ``shape`` (PLANAR, CYLINDER, BALL), ``item`` index
    (-1: none), and ``center``/``radius``/``z0`` of cylinders and spheres. The last row is
    the sky."""

    normal: np.ndarray
    u_coef: np.ndarray
    v_coef: np.ndarray
    material: np.ndarray
    group: np.ndarray
    shape: np.ndarray
    item: np.ndarray
    center: np.ndarray
    radius: np.ndarray
    z0: np.ndarray

    @property
    def sky(self) -> int:
        return len(self.group) - 1


@dataclass
class Hits:
    """What the ray of each pixel hits first.

    ``s``: horizontal distance (H, W) float32 metres (0 for sky); ``depth``: distance along
    the ray (H, W) float32 metres, 0 where nothing is hit (sky); ``surface``: (H, W) int32 row
    of ``surfaces``; ``wall_s``/``wall_id``: per column, the horizontal distance to the room's
    wall and that wall's index (inf / -1 outdoors); ``hx``, ``hy`` (W,) the horizontal unit
    direction of each column, ``cos``/``sin``/``tan`` (H,) of each row's latitude.
    """

    s: np.ndarray
    depth: np.ndarray
    surface: np.ndarray
    surfaces: Surfaces
    camera: np.ndarray
    hx: np.ndarray
    hy: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    tan: np.ndarray
    wall_s: np.ndarray
    wall_id: np.ndarray
    _points: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World coordinates (x, y, z) of every hit, three (H, W) float32 arrays."""
        if self._points is None:
            cam = self.camera.astype(np.float32)
            s = self.s
            x = s * self.hx.astype(np.float32)[None, :] + cam[0]
            y = s * self.hy.astype(np.float32)[None, :] + cam[1]
            z = s * self.tan.astype(np.float32)[:, None] + cam[2]
            self._points = (x, y, z)
        return self._points

    def directions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray directions as broadcastable float32 factors: (cos*hx, cos*hy, sin)."""
        c = self.cos.astype(np.float32)[:, None]
        return (
            c * self.hx.astype(np.float32)[None, :],
            c * self.hy.astype(np.float32)[None, :],
            np.broadcast_to(self.sin.astype(np.float32)[:, None], self.s.shape),
        )


# --------------------------------------------------------------------------------------------
# Surface table
# --------------------------------------------------------------------------------------------


class _Table:
    def __init__(self) -> None:
        self.rows: list[tuple] = []

    def add(
        self, normal, u_coef, v_coef, material: int, group: int, shape: int = PLANAR,
        item: int = -1, center=(0.0, 0.0, 0.0), radius: float = 0.0, z0: float = 0.0,
    ) -> int:  # fmt: skip
        self.rows.append((normal, u_coef, v_coef, material, group, shape, item, center, radius, z0))
        return len(self.rows) - 1

    def build(self) -> Surfaces:
        cols = list(zip(*self.rows, strict=True))
        f = np.float64
        return Surfaces(
            normal=np.array(cols[0], f), u_coef=np.array(cols[1], f), v_coef=np.array(cols[2], f),
            material=np.array(cols[3], np.int32), group=np.array(cols[4], np.int32),
            shape=np.array(cols[5], np.int32), item=np.array(cols[6], np.int32),
            center=np.array(cols[7], f), radius=np.array(cols[8], f), z0=np.array(cols[9], f),
        )  # fmt: skip


def ccw(polygon: np.ndarray) -> np.ndarray:
    """``polygon`` (n, 2) in counter-clockwise order (reversed if its signed area is < 0)."""
    x, y = polygon[:, 0], polygon[:, 1]
    area = np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return polygon if area >= 0 else polygon[::-1].copy()


def _edge_frames(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start points, unit directions and lengths of the edges of a closed polygon."""
    vec = np.roll(poly, -1, axis=0) - poly
    length = np.linalg.norm(vec, axis=1)
    return poly, vec / length[:, None], length


def _plane_uv(origin: np.ndarray, e: np.ndarray) -> tuple[list, list]:
    """(u, v) coefficients of a horizontal surface: u along ``e``, v across, from ``origin``."""
    n = np.array([-e[1], e[0]])
    return [e[0], e[1], 0.0, -float(e @ origin)], [n[0], n[1], 0.0, -float(n @ origin)]


# --------------------------------------------------------------------------------------------
# 2D intersections per column
# --------------------------------------------------------------------------------------------


def _ray_segments(o: np.ndarray, hx: np.ndarray, hy: np.ndarray, poly: np.ndarray):
    """Nearest positive hit distance (W,) and segment index of each 2D ray with the closed
    polyline ``poly`` (inf / -1 where none)."""
    a = poly[:, None, :]
    e = (np.roll(poly, -1, axis=0) - poly)[:, None, :]
    ao = a - o
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = hx * e[..., 1] - hy * e[..., 0]  # cross(h, e)
        s = (ao[..., 0] * e[..., 1] - ao[..., 1] * e[..., 0]) / denom
        t = (ao[..., 0] * hy - ao[..., 1] * hx) / denom
        ok = (s > 1e-9) & (t >= 0.0) & (t <= 1.0) & np.isfinite(s)
    s = np.where(ok, s, np.inf)
    idx = np.argmin(s, axis=0)
    best = s[idx, np.arange(s.shape[1])]
    return best, np.where(np.isfinite(best), idx, -1)


def _ray_convex(o: np.ndarray, hx: np.ndarray, hy: np.ndarray, poly: np.ndarray):
    """Entry and exit distances (W,) of 2D rays through a convex CCW polygon, and the index
    of the entry edge (Cyrus-Beck). Columns that miss have entry >= exit."""
    start, e, _ = _edge_frames(poly)
    nx, ny = e[:, 1:2], -e[:, 0:1]  # outward normals of a CCW polygon
    num = (nx[:, 0] * start[:, 0] + ny[:, 0] * start[:, 1]) - (nx[:, 0] * o[0] + ny[:, 0] * o[1])
    den = nx * hx + ny * hy
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num[:, None] / den
    lower = np.where(den < 0, ratio, -np.inf)
    lower = np.where((den == 0) & (num[:, None] < 0), np.inf, lower)
    upper = np.where(den > 0, ratio, np.inf)
    edge = np.argmax(lower, axis=0)
    return lower[edge, np.arange(lower.shape[1])], upper.min(axis=0), edge


def _ray_circle(o: np.ndarray, hx: np.ndarray, hy: np.ndarray, c: np.ndarray, r: float):
    ox, oy = o[0] - c[0], o[1] - c[1]
    b = hx * ox + hy * oy
    disc = b * b - (ox * ox + oy * oy - r * r)
    root = np.sqrt(np.maximum(disc, 0.0))
    miss = disc <= 0
    return np.where(miss, np.inf, -b - root), np.where(miss, -np.inf, -b + root)


def _runs(mask: np.ndarray) -> list[slice]:
    """Slices of the runs of True in a 1D boolean array."""
    if not mask.any():
        return []
    m = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [slice(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


# --------------------------------------------------------------------------------------------
# Casting
# --------------------------------------------------------------------------------------------


def cast(scene: Scene, height: int, width: int | None = None) -> Hits:
    """Cast the rays of every pixel centre of an H x W (default W = 2H) panorama."""
    width = 2 * height if width is None else width
    return cast_grid(scene, longitudes(width), latitudes(height))


def cast_grid(scene: Scene, lon: np.ndarray, lat: np.ndarray) -> Hits:
    """Cast the rays of a grid of longitudes (W,) and latitudes (H,) in radians (the rotation
    core's convention), with |latitude| < pi/2."""
    lon, lat = np.asarray(lon, np.float64), np.asarray(lat, np.float64)
    horizontal = lonlat_to_direction(lon, np.zeros_like(lon))
    hx, hy = horizontal[:, 0], horizontal[:, 1]
    vertical = lonlat_to_direction(np.zeros_like(lat), lat)
    cos, sin = vertical[:, 0], vertical[:, 2]
    tan = sin / cos
    cam = np.asarray(scene.camera, np.float64)
    o = cam[:2]
    width = len(lon)
    table = _Table()

    # floor, ceiling, walls
    up, down = [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]
    room = ccw(np.asarray(scene.room, np.float64)) if scene.room else np.zeros((0, 2))
    axis = _edge_frames(room)[1][0] if len(room) else np.array([1.0, 0.0])
    uv = _plane_uv(np.zeros(2), axis)
    floor = table.add(up, *uv, scene.floor_material, FLOOR)
    ceiling = table.add(down, *uv, scene.ceiling_material, CEILING)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_plane = np.where(
            tan < 0, cam[2] / -tan, (scene.ceiling - cam[2]) / tan if len(room) else np.inf
        )
    if len(room):
        start, e, _ = _edge_frames(room)
        walls = [
            table.add(
                [-d[1], d[0], 0.0],
                [d[0], d[1], 0.0, -float(d @ a)],
                [0, 0, 1.0, 0],
                scene.wall_materials[k],
                WALL,
            )
            for k, (a, d) in enumerate(zip(start, e, strict=True))
        ]
        wall_s, wall_id = _ray_segments(o, hx, hy, room)
        wall_sid = np.asarray(walls, np.int32)[wall_id]
        near_wall = wall_s[None, :] < s_plane[:, None]
        s = np.where(near_wall, wall_s[None, :], s_plane[:, None]).astype(np.float32)
        sid = np.where(near_wall, wall_sid[None, :], np.where(tan < 0, floor, ceiling)[:, None])
        sid = sid.astype(np.int32)
    else:
        wall_s, wall_id = np.full(width, np.inf), np.full(width, -1)
        s = np.repeat(s_plane.astype(np.float32)[:, None], width, axis=1)
        sid = np.repeat(np.where(tan < 0, floor, -1).astype(np.int32)[:, None], width, axis=1)

    # prisms
    for prism in scene.prisms:
        if prism.radius > 0:
            c = np.asarray(prism.center, np.float64)
            s_in, s_out = _ray_circle(o, hx, hy, c, prism.radius)
            side = table.add(
                up,
                [0, 0, 0, 0],
                [0, 0, 1.0, -prism.z0],
                prism.material,
                SIDE,
                CYLINDER,
                prism.item,
                (c[0], c[1], 0.0),
                prism.radius,
                prism.z0,
            )
            side_ids = np.full(width, side, np.int32)  # fmt: skip
            cap_uv = _plane_uv(c, np.array([1.0, 0.0]))
        else:
            poly = ccw(np.asarray(prism.footprint, np.float64))
            s_in, s_out, edge = _ray_convex(o, hx, hy, poly)
            start, e, _ = _edge_frames(poly)
            first = len(table.rows)
            for a, d in zip(start, e, strict=True):
                outward, u_coef = [d[1], -d[0], 0.0], [d[0], d[1], 0.0, -float(d @ a)]
                v_coef = [0, 0, 1.0, -prism.z0]
                table.add(outward, u_coef, v_coef, prism.material, SIDE, PLANAR, prism.item)
            side_ids = (first + edge).astype(np.int32)
            cap_uv = _plane_uv(poly[0], e[0])
        top = table.add(up, *cap_uv, prism.cap_material, TOP, PLANAR, prism.item)
        bottom = table.add(down, *cap_uv, prism.cap_material, BOTTOM, PLANAR, prism.item)
        cols = (s_in < s_out) & (s_out > 0)
        if not cols.any():
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            za, zb = (prism.z0 - cam[2]) / tan, (prism.z1 - cam[2]) / tan
        lo, hi = np.where(tan > 0, za, zb), np.where(tan > 0, zb, za)
        level = tan == 0  # horizontal rays: inside the z range everywhere, or nowhere
        inside = prism.z0 <= cam[2] <= prism.z1
        lo = np.where(level, -np.inf if inside else np.inf, lo)
        hi = np.where(level, np.inf if inside else -np.inf, hi)
        rows = (hi > 0) & (lo < s_out[cols].max()) & (hi > s_in[cols].min())
        cap_ids = np.where(tan < 0, top, bottom).astype(np.int32)
        s_in32, s_out32 = s_in.astype(np.float32), s_out.astype(np.float32)
        lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
        for rs in _runs(rows):
            for cs in _runs(cols):
                t_side, t_cap = s_in32[None, cs], lo32[rs, None]
                entry = np.maximum(t_side, t_cap)
                exit_ = np.minimum(s_out32[None, cs], hi32[rs, None])
                current = s[rs, cs]
                hit = (entry < exit_) & (entry > 0) & (entry < current)
                np.copyto(current, entry, where=hit)
                ids = np.where(t_side >= t_cap, side_ids[None, cs], cap_ids[rs, None])
                np.copyto(sid[rs, cs], ids, where=hit)

    # spheres, per pixel inside their angular bounding box
    for sphere in scene.spheres:
        c = np.asarray(sphere.center, np.float64)
        oc = cam - c
        dist = float(np.linalg.norm(oc))
        if dist <= sphere.radius:
            continue
        ball = table.add(up, [0, 0, 0, 0], [0, 0, 0, 0], sphere.material, SPHERE, BALL,
                         sphere.item, tuple(c), sphere.radius, 0.0)  # fmt: skip
        lon_c, lat_c = direction_to_lonlat(c - cam)
        half = float(np.arcsin(sphere.radius / dist))
        margin = np.pi / len(lat)
        rows = np.abs(lat - lat_c) <= half + margin
        if np.cos(lat_c) > np.sin(half) + 1e-6:
            spread = float(np.arcsin(np.sin(half) / np.cos(lat_c)))
            gap = np.abs(np.angle(np.exp(1j * (lon - lon_c))))
            cols = gap <= spread + 2 * np.pi / len(lon)
        else:
            cols = np.ones(width, bool)
        b_col = hx * oc[0] + hy * oc[1]
        cc = float(oc @ oc) - sphere.radius**2
        for rs in _runs(rows):
            for cs in _runs(cols):
                b = cos[rs, None] * b_col[None, cs] + sin[rs, None] * oc[2]
                disc = b * b - cc
                t = -b - np.sqrt(np.maximum(disc, 0.0))
                s_hit = (t * cos[rs, None]).astype(np.float32)
                current = s[rs, cs]
                hit = (disc > 0) & (t > 0) & (s_hit < current)
                np.copyto(current, s_hit, where=hit)
                np.copyto(sid[rs, cs], np.int32(ball), where=hit)

    sky = table.add(down, [0, 0, 0, 0], [0, 0, 0, 0], 0, SKY)
    surfaces = table.build()
    is_sky = sid < 0
    sid[is_sky] = sky
    s[is_sky] = 0.0
    depth = s * (1.0 / cos).astype(np.float32)[:, None]
    return Hits(s, depth, sid, surfaces, cam, hx, hy, cos, sin, tan, wall_s, wall_id)


def attributes(hits: Hits, scale: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-pixel float32 normals ``nx, ny, nz``, texture coordinates ``u, v`` and ``material``,
    ``group`` and ``surface`` (intp) of the surfaces hit.

    (u, v) are metres on the surface, times ``scale`` (n_materials, 2) texels per metre of
    each material when given.
    """
    surf = hits.surfaces
    sid = hits.surface.astype(np.intp)
    x, y, z = hits.points()
    per_surface = np.ones((len(surf.group), 2)) if scale is None else scale[surf.material]
    out: dict[str, np.ndarray] = {"surface": sid}
    for k, name in enumerate(("nx", "ny", "nz")):
        out[name] = np.take(surf.normal[:, k].astype(np.float32), sid)
    for j, (name, coef) in enumerate((("u", surf.u_coef), ("v", surf.v_coef))):
        c = (coef * per_surface[:, j : j + 1]).astype(np.float32)
        val = np.take(c[:, 3], sid)
        for k, p in enumerate((x, y, z)):
            if np.any(c[:, k]):
                val += np.take(c[:, k], sid) * p
        out[name] = val
    out["material"] = np.take(surf.material.astype(np.intp), sid)
    out["group"] = np.take(surf.group, sid)
    curved_surfaces = np.flatnonzero(surf.shape != PLANAR)
    if curved_surfaces.size:
        lookup = np.zeros(len(surf.group), bool)
        lookup[curved_surfaces] = True
        curved = np.flatnonzero(np.take(lookup, sid))
    else:
        curved = np.zeros(0, np.intp)
    if curved.size:
        ids = sid.ravel()[curved]
        c, r = surf.center[ids], surf.radius[ids]
        px, py, pz = (a.ravel()[curved].astype(np.float64) for a in (x, y, z))
        ball = surf.shape[ids] == BALL
        nx, ny = (px - c[:, 0]) / r, (py - c[:, 1]) / r
        nz = np.where(ball, (pz - c[:, 2]) / r, 0.0)
        angle = np.arctan2(ny, nx) * r * per_surface[ids, 0]
        v = np.where(ball, np.arcsin(np.clip(nz, -1, 1)) * r, pz - surf.z0[ids])
        v = v * per_surface[ids, 1]
        for name, val in (("nx", nx), ("ny", ny), ("nz", nz), ("u", angle), ("v", v)):
            out[name].ravel()[curved] = val
    return out
