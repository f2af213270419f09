"""Lighting, analytic ambient occlusion, sky and tone mapping of a ray-cast scene.

Radiance is computed in linear RGB: albedo (from the texture atlas) times the irradiance of
ambient light, point lights (ceiling lamps), windows (small area lights), sun light entering
through windows (exact patches: a point is lit where its ray to the sun passes through a
window) or the outdoor sun with ground shadows, all multiplied by an analytic ambient
occlusion (darkening from distances to the floor, the ceiling, the walls and the contact
area of furniture); emissive surfaces add their own radiance and glossy floors reflect
windows and lamps. Auto exposure, a filmic curve, bloom, sensor noise and sRGB encoding give
the uint8 picture. No extra rays are cast.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from service.geometry.sphere import direction_to_lonlat, lonlat_to_pixel
from service.synthetic import raycast
from service.synthetic.raycast import Hits
from service.synthetic.scene import Scene, Window
from service.synthetic.textures import TILE, Atlas, NoiseBank, srgb_to_linear

F32 = np.float32


def _ramp(x: np.ndarray) -> np.ndarray:
    """clip(x + 0.5, 0, 1): a soft step of width 1 centred at 0."""
    return np.clip(x + F32(0.5), F32(0.0), F32(1.0))


def _through_window(
    p: tuple[np.ndarray, np.ndarray, np.ndarray],
    direction: tuple,
    win: Window,
    soft0: float,
    soft_k: float,
) -> np.ndarray | None:
    """Soft mask of the points ``p`` whose ray along ``direction`` leaves through ``win``."""
    cx, cy = win.center
    nx, ny = win.inward
    ex, ey = -ny, nx
    dx, dy, dz = direction
    dn = dx * nx + dy * ny
    if np.isscalar(dn) and dn > -0.02:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        rx, ry = p[0] - F32(cx), p[1] - F32(cy)
        t = (rx * F32(nx) + ry * F32(ny)) / -np.asarray(dn, F32)
        t = np.where(t > 0, t, F32(np.inf))
        lateral = rx * F32(ex) + ry * F32(ey) + t * (dx * ex + dy * ey)
        qz = p[2] + t * dz
        inv = F32(1.0) / (F32(soft0) + F32(soft_k) * t)
        mask = _ramp((F32(win.width / 2) - np.abs(lateral)) * inv)
        mask *= _ramp((qz - F32(win.z0)) * inv)
        mask *= _ramp((F32(win.z1) - qz) * inv)
    return np.nan_to_num(mask, copy=False)


def _item_bbox(hits: Hits, footprint: np.ndarray, grow: float) -> tuple[slice, slice] | None:
    """Rows and columns of the image where the floor within ``grow`` m of ``footprint`` is."""
    cam = hits.camera
    h, w = hits.s.shape
    c = footprint.mean(axis=0)
    pts = np.concatenate([footprint, c + (footprint - c) * (1 + grow / max(
        np.linalg.norm(footprint - c, axis=1).min(), 1e-3))])  # fmt: skip
    rel = pts - cam[:2]
    dist = np.linalg.norm(rel, axis=1)
    if dist.min() < 0.3:
        return None
    lon, _ = direction_to_lonlat(np.concatenate([rel, np.zeros((len(rel), 1))], axis=1))
    lon_c, _ = direction_to_lonlat(np.array([c[0] - cam[0], c[1] - cam[1], 0.0]))
    rel_lon = np.angle(np.exp(1j * (lon - lon_c)))
    far, near = math.atan2(-cam[2], dist.max()), math.atan2(-cam[2], dist.min())
    u, r = lonlat_to_pixel(np.array([lon_c + rel_lon.min(), lon_c + rel_lon.max()]),
                           np.array([far, near]), w, h)  # fmt: skip
    r0, r1 = max(0, int(r[0]) - 1), min(h, int(r[1]) + 2)
    u0, u1 = math.floor(u[0]) - 1, math.ceil(u[1]) + 2
    if r0 >= r1 or u1 - u0 >= w:
        return None
    return slice(r0, r1), slice(u0, u1)


def _contact_occlusion(scene: Scene, hits: Hits, ground: np.ndarray, ao: np.ndarray) -> None:
    """Darken the floor under and around each item (``ao`` is updated in place)."""
    x, y, _ = hits.points()
    w = hits.s.shape[1]
    for item in scene.items:
        if item.occlusion <= 0:
            continue
        poly = raycast.ccw(np.asarray(item.footprint, np.float64))
        reach = 0.12 + 0.25 * min(item.height, 2.0) if item.kind != "building" else 1.5
        box = _item_bbox(hits, poly, reach * 2.5)
        if box is None:
            continue
        rs, cs = box
        cols = np.arange(cs.start, cs.stop) % w
        px, py = x[rs][:, cols], y[rs][:, cols]
        start, e, _ = raycast._edge_frames(poly)
        sdf = None
        for a, d in zip(start, e, strict=True):
            dist = (px - F32(a[0])) * F32(d[1]) - (py - F32(a[1])) * F32(d[0])
            sdf = dist if sdf is None else np.maximum(sdf, dist)
        strength = np.where(
            sdf < 0, F32(item.occlusion * 0.9), F32(item.occlusion) * np.exp(-sdf / F32(reach))
        )
        block = ao[rs][:, cols]
        block *= np.where(ground[rs][:, cols], F32(1.0) - strength, F32(1.0))
        ao[rs.start : rs.stop, cols] = block


def _occlusion(scene: Scene, hits: Hits, att: dict[str, np.ndarray]) -> np.ndarray:
    """Analytic ambient occlusion in [0, 1], (H, W) float32."""
    _, _, z = hits.points()
    group, nz = att["group"], att["nz"]
    ao = np.ones(hits.s.shape, F32)
    vertical = np.abs(nz) < 0.5
    near_floor = F32(1.0) - F32(0.45) * np.exp(-np.maximum(z, 0) / F32(0.18))
    ao *= np.where(vertical, near_floor, F32(1.0))
    if scene.kind == "indoor":
        ceiling = F32(scene.ceiling)
        near_ceiling = F32(1.0) - F32(0.3) * np.exp(-np.maximum(ceiling - z, 0) / F32(0.25))
        ao *= np.where(vertical, near_ceiling, F32(1.0))
        # floor and ceiling near the wall that each column looks at
        room = raycast.ccw(np.asarray(scene.room, np.float64))
        start, e, length = raycast._edge_frames(room)
        wid = hits.wall_id
        normal_dot = np.abs(hits.hx * -e[wid, 1] + hits.hy * e[wid, 0])
        perp = (hits.wall_s.astype(F32)[None, :] - hits.s) * normal_dot.astype(F32)[None, :]
        plane = (group == raycast.FLOOR) | (group == raycast.CEILING)
        ao *= np.where(plane, F32(1.0) - F32(0.4) * np.exp(-perp / F32(0.35)), F32(1.0))
        # walls near concave corners, per column
        hit = hits.camera[:2] + hits.wall_s[:, None] * np.stack([hits.hx, hits.hy], axis=1)
        along = np.sum((hit - start[wid]) * e[wid], axis=1)
        prev = np.roll(e, 1, axis=0)
        turn = prev[:, 0] * e[:, 1] - prev[:, 1] * e[:, 0]  # > 0: a concave corner
        d0 = np.where(turn[wid] > 0, along, np.inf)
        d1 = np.where(np.roll(turn, -1)[wid] > 0, length[wid] - along, np.inf)
        corner = 1.0 - 0.35 * np.exp(-np.minimum(d0, d1) / 0.3)
        ao *= np.where(group == raycast.WALL, corner.astype(F32)[None, :], F32(1.0))
    ground = (att["nz"] > 0.9) & (z < 0.05)
    _contact_occlusion(scene, hits, ground, ao)
    return ao


def _sky(scene: Scene, hits: Hits, bank: NoiseBank, rows: slice) -> np.ndarray:
    """Linear RGB of the sky in ``rows`` (all columns)."""
    dx, dy, dz = (np.broadcast_to(a[rows], (rows.stop - rows.start, hits.s.shape[1]))
                  for a in hits.directions())  # fmt: skip
    sun = np.asarray(scene.sun, F32)
    haze = F32(scene.sky.get("haze", 0.5))
    el = np.clip(dz, 0, 1)
    zenith = np.array([0.10, 0.22, 0.55], F32) * (F32(1.0) - F32(0.5) * haze)
    horizon = np.array([0.65, 0.75, 0.85], F32)
    t = np.power(el, F32(0.45))[..., None]
    color = horizon + (zenith - horizon) * t
    cos_sun = dx * sun[0] + dy * sun[1] + dz * sun[2]
    glow = np.exp((cos_sun - F32(1.0)) * F32(6.0)) * F32(0.6) + np.exp(
        (cos_sun - F32(1.0)) * F32(800.0)
    ) * F32(40.0)
    color = color + glow[..., None] * np.array([1.0, 0.9, 0.75], F32)
    cover = F32(scene.sky.get("cloud", 0.4))
    clouds = bank.fbm(4, 4)
    scale = F32(TILE * 0.35)
    inv = scale / (dz + F32(0.12))
    mx, my = dx * inv, dy * inv
    density = cv2.remap(clouds, mx.astype(F32), my.astype(F32), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_WRAP)  # fmt: skip
    amount = np.clip((density - (F32(0.75) - F32(0.5) * cover)) * F32(3.0), 0, 1)
    amount *= np.clip(dz * F32(8.0), 0, 1)
    lit = F32(0.75) + F32(0.35) * np.clip(cos_sun, 0, 1)
    cloud_col = (
        np.array([0.95, 0.95, 0.97], F32) * (lit * (F32(1.05) - F32(0.4) * density))[..., None]
    )
    return color + (cloud_col - color) * amount[..., None]


def _ground_shadows(scene: Scene, hits: Hits, ground: np.ndarray) -> np.ndarray:
    """1 where outdoor ground is in sunlight, 0 in the shadow of buildings and trees."""
    x, y, z = hits.points()
    light = np.ones(hits.s.shape, F32)
    sun = np.asarray(scene.sun, np.float64)
    shift = -sun[:2] / max(sun[2], 0.05)
    w = hits.s.shape[1]
    for prism in scene.prisms:
        if prism.radius > 0 or prism.z1 < 0.5:
            continue
        base = np.asarray(prism.footprint, np.float64)
        hull = _convex_hull(np.concatenate([base, base + shift * prism.z1]))
        box = _item_bbox(hits, hull, 0.3)
        if box is None:
            continue
        rs, cs = box
        cols = np.arange(cs.start, cs.stop) % w
        px, py = x[rs][:, cols], y[rs][:, cols]
        start, e, _ = raycast._edge_frames(hull)
        sdf = None
        for a, d in zip(start, e, strict=True):
            dist = (px - F32(a[0])) * F32(d[1]) - (py - F32(a[1])) * F32(d[0])
            sdf = dist if sdf is None else np.maximum(sdf, dist)
        block = light[rs][:, cols] * np.where(ground[rs][:, cols], _ramp(sdf * F32(4.0)), 1)
        light[rs.start : rs.stop, cols] = block
    for sphere in scene.spheres:
        c = np.asarray(sphere.center, np.float64)
        foot = c[:2] + shift * c[2]
        r = sphere.radius / max(sun[2], 0.05)
        box = _item_bbox(hits, foot + r * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1.0]]), 0.2)
        if box is None:
            continue
        rs, cs = box
        cols = np.arange(cs.start, cs.stop) % w
        wx, wy = F32(c[0]) - x[rs][:, cols], F32(c[1]) - y[rs][:, cols]
        wz = F32(c[2]) - z[rs][:, cols]
        proj = wx * F32(sun[0]) + wy * F32(sun[1]) + wz * F32(sun[2])
        d2 = wx * wx + wy * wy + wz * wz - proj * proj
        dist = np.sqrt(np.maximum(d2, 0)) / F32(sphere.radius)
        holes = F32(0.15)
        shade = np.where(proj > 0, np.clip((dist - F32(0.85)) * F32(5.0), holes, 1), 1)
        block = light[rs][:, cols] * np.where(ground[rs][:, cols], shade, 1)
        light[rs.start : rs.stop, cols] = block
    return light


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of 2D points."""
    pts = sorted({(round(float(a), 9), round(float(b), 9)) for a, b in points})

    def half(seq: list) -> list:
        out: list = []
        for p in seq:
            while (
                len(out) >= 2
                and (
                    (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                    - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])
                )
                <= 0
            ):
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], np.float64)


def _lamp_glints(
    scene: Scene, hits: Hits, rows: slice, shiny: np.ndarray, p: tuple, d: tuple
) -> np.ndarray:
    """Mirror images of the lamps in glossy upward-facing surfaces (rows ``rows`` only)."""
    x, y, z = (a[rows] for a in p)
    dx, dy, dz = (np.broadcast_to(a, hits.s.shape)[rows] for a in d)
    out = np.zeros(x.shape, F32)
    rz = -dz
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_rz = np.where(rz > 0, F32(1.0) / rz, F32(0.0))
    for light in scene.lights:
        lz = F32(light.position[2]) - z
        t = lz * inv_rz
        qx = F32(light.position[0]) - x - t * dx
        qy = F32(light.position[1]) - y - t * dy
        glint = np.exp(-(qx * qx + qy * qy) / (F32(0.02) + F32(0.01) * t * t))
        out += glint * F32(np.mean(light.intensity) * 3.0)
    return out * shiny[rows]


def shade(scene: Scene, hits: Hits, rng: np.random.Generator) -> np.ndarray:
    """The tone-mapped sRGB uint8 picture (H, W, 3) of the ray-cast ``hits`` of ``scene``."""
    height = hits.s.shape[0]
    atlas = Atlas(scene.materials, rng)
    scale = np.array([m.texels_per_m for m in scene.materials], np.float64).reshape(-1, 2)
    att = raycast.attributes(hits, scale)
    material = att["material"]
    x, y, z = hits.points()
    p = (x, y, z)
    d = hits.directions()
    dx, dy, dz = d
    nx, ny, nz = att["nx"], att["ny"], att["nz"]
    cos_view = np.abs(nx * dx + ny * dy + nz * dz)
    texels = hits.depth * np.take(scale.max(axis=1).astype(F32) * F32(math.pi / height), material)
    texels /= np.maximum(cos_view, F32(0.2))
    albedo = atlas.sample(material, att["u"], att["v"], texels)
    emission = np.take(np.array([m.emission for m in scene.materials], F32), material)
    gloss = np.take(np.array([m.gloss for m in scene.materials], F32), material)
    ao = _occlusion(scene, hits, att)
    lit_ao = F32(0.35) + F32(0.65) * ao
    zeros = np.zeros(hits.s.shape, F32)
    e_lamp, e_sky, e_sun, spec_lamp, spec_sky = zeros, zeros.copy(), zeros.copy(), None, None
    e_lamp = zeros.copy()
    lamp_color = (
        np.mean([light.intensity for light in scene.lights], axis=0) if scene.lights else np.ones(3)
    )
    lamp_color = np.asarray(lamp_color, F32) / max(float(np.mean(lamp_color)), 1e-6)
    for light in scene.lights:
        lx, ly, lz = (F32(light.position[k]) - p[k] for k in range(3))
        d2 = lx * lx + ly * ly + lz * lz
        inv = F32(1.0) / np.sqrt(d2)
        ndl = np.maximum((nx * lx + ny * ly + nz * lz) * inv, F32(0.0))
        down = F32(0.1) + F32(0.9) * np.maximum(lz * inv, F32(0.0))  # shades face down
        e_lamp += ndl * down * F32(np.mean(light.intensity)) / (d2 + F32(0.05))
    e_lamp *= lit_ao
    sun = np.asarray(scene.sun, F32)
    ndl_sun = np.maximum(nx * sun[0] + ny * sun[1] + nz * sun[2], F32(0.0))
    if scene.kind == "indoor":
        sky_color = np.array([0.85, 0.92, 1.0], F32) * F32(scene.sky["window"])
        down_rows = slice(int(np.flatnonzero(hits.tan < 0)[0]), height)
        shiny = gloss * (F32(0.04) + F32(0.5) * (F32(1.0) - cos_view) ** 5) * (nz > 0.9)
        spec_lamp = np.zeros(hits.s.shape, F32)
        spec_lamp[down_rows] = _lamp_glints(scene, hits, down_rows, shiny, p, d)
        spec_sky = np.zeros(hits.s.shape, F32)
        low = tuple(a[down_rows] for a in p)
        reflected = (dx[down_rows], dy[down_rows], -np.broadcast_to(dz, x.shape)[down_rows])
        for win in scene.windows:
            area = win.width * (win.z1 - win.z0)
            cx, cy = win.center
            vx, vy, vz = F32(cx) - x, F32(cy) - y, F32((win.z0 + win.z1) / 2) - z
            d2 = vx * vx + vy * vy + vz * vz
            inv = F32(1.0) / np.sqrt(d2)
            cos_s = np.maximum((nx * vx + ny * vy + nz * vz) * inv, F32(0.0))
            cos_w = np.maximum((F32(-win.inward[0]) * vx - F32(win.inward[1]) * vy) * inv, 0)
            e_sky += cos_s * cos_w * F32(area / math.pi) / (d2 + F32(area * 0.25))
            if scene.sun_strength > 0:
                patch = _through_window(p, tuple(float(c) for c in sun), win, 0.01, 0.012)
                if patch is not None:
                    e_sun += patch
            refl = _through_window(low, reflected, win, 0.03, 0.05)
            if refl is not None:
                spec_sky[down_rows] += refl * shiny[down_rows] * F32(0.8)
        e_sky *= lit_ao
        e_sun *= ndl_sun * (F32(0.5) + F32(0.5) * ao)
        sun_color = np.array([1.0, 0.9, 0.75], F32) * F32(scene.sun_strength)
    else:
        sky_color = np.array([0.0, 0.0, 0.0], F32)
        ground = (nz > 0.9) & (z < 0.2)
        if scene.sun_strength > 0:
            e_sun = ndl_sun * _ground_shadows(scene, hits, ground) * (F32(0.4) + F32(0.6) * ao)
        sun_color = np.array([1.0, 0.95, 0.88], F32) * F32(scene.sun_strength)
    hemi = (F32(0.8) + F32(0.2) * nz) * ao
    amb = np.asarray(scene.ambient, F32)
    if scene.kind == "indoor":
        # one diffuse bounce, as a uniform term: the mean direct light on the room's surfaces,
        # reflected by an average albedo; it reaches downward-facing surfaces (the ceiling) too
        direct = e_lamp[::8, ::8] * np.mean(lamp_color) + e_sky[::8, ::8] * np.mean(sky_color)
        direct = direct + e_sun[::8, ::8] * F32(np.mean(sun_color))
        bounce = F32(0.35 * float(np.mean(direct)))
        hemi = hemi + (F32(0.9) - F32(0.3) * nz) * ao * (bounce / max(float(amb.mean()), 1e-3))
    if scene.kind == "outdoor":
        hemi = hemi * (F32(0.75) + F32(0.25) * nz)
    not_glowing = (emission == 0).astype(F32)
    planes = []
    for c in range(3):
        irr = hemi * amb[c] + e_sun * sun_color[c]
        if scene.lights:
            irr += e_lamp * lamp_color[c]
        if scene.kind == "indoor":
            irr += e_sky * sky_color[c]
        planes.append(irr * not_glowing + emission)
    radiance = albedo * cv2.merge(planes)
    if spec_lamp is not None:
        rows = down_rows
        spec = [spec_lamp[rows] * lamp_color[c] + spec_sky[rows] * sky_color[c] for c in range(3)]
        radiance[rows] += cv2.merge(spec)

    sky = att["group"] == raycast.SKY
    if sky.any():
        rows = slice(0, int(np.flatnonzero(sky.any(axis=1)).max()) + 1)
        sky_rgb = _sky(scene, hits, atlas.bank, rows) * F32(1.2)
        haze_dist = F32(80.0 + 400.0 * (1.0 - scene.sky.get("haze", 0.5)))
        fog = (F32(1.0) - np.exp(-hits.depth / haze_dist)) * ~sky
        horizon = np.array([0.65, 0.75, 0.85], F32) * F32(1.2)
        radiance += (horizon - radiance) * fog[..., None]
        np.copyto(radiance[rows], sky_rgb, where=sky[rows][..., None])
    return tone_map(radiance, scene, rng, emission > 0)


def tone_map(
    radiance: np.ndarray, scene: Scene, rng: np.random.Generator, glowing: np.ndarray
) -> np.ndarray:
    """Auto exposure, white balance, bloom, filmic curve, sensor noise and sRGB encoding of a
    linear RGB (H, W, 3) float32 image; returns (H, W, 3) uint8."""
    h, w = radiance.shape[:2]
    weights = np.array([0.2126, 0.7152, 0.0722], F32)
    lum = radiance[::4, ::4] @ weights
    mask = ~glowing[::4, ::4]
    key = float(np.percentile(lum[mask], 55)) if mask.any() else 0.18
    gain = scene.exposure * 0.2 / max(key, 1e-4)
    balance = rng.uniform(0.93, 1.07, 3)
    balance = balance / balance.mean() * gain
    x = cv2.transform(radiance, np.diag(balance).astype(F32))
    small = cv2.resize(x, (max(1, w // 8), max(1, h // 8)), interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(np.maximum(small - F32(1.0), F32(0.0)), (0, 0), max(1.0, w / 400))
    x += cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR) * F32(0.25)
    noise = rng.standard_normal((128, 128, 3), dtype=np.float32) * F32(0.004 * _LUT_SCALE)
    noise = np.tile(noise, (-(-h // 128), -(-w // 128), 1))[:h, :w]
    enc = np.sqrt(np.maximum(x, F32(0.0), out=x), out=x)
    enc *= F32(_LUT_SCALE)
    enc += noise
    np.clip(enc, F32(0.0), F32(len(_LUT) - 1), out=enc)
    return cv2.GaussianBlur(np.take(_LUT, enc.astype(np.intp)), (3, 3), 0.5)


def _make_lut() -> tuple[np.ndarray, float]:
    """uint8 sRGB of the ACES-like filmic curve, indexed by sqrt(linear) * scale."""
    size, top = 4096, 16.0
    scale = (size - 1) / math.sqrt(top)
    lin = (np.arange(size) / scale) ** 2
    film = lin * (2.51 * lin + 0.03) / (lin * (2.43 * lin + 0.59) + 0.14)
    film = np.clip(film, 0.0, 1.0)
    srgb = np.where(film <= 0.0031308, 12.92 * film, 1.055 * film ** (1 / 2.4) - 0.055)
    return np.round(255.0 * srgb).astype(np.uint8), scale


_LUT, _LUT_SCALE = _make_lut()

__all__ = ["shade", "srgb_to_linear", "tone_map"]
