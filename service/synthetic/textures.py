"""Procedural, tileable material textures and their mip-mapped atlas.

Every texture is a TILE x TILE linear-RGB float32 tile indexed ``[v, u]`` (row 0 is v = 0, the
bottom of a wall), built from a per-scene bank of tileable value-noise fields, so that a scene
needs no image files. ``Atlas.sample`` looks the tiles up at texture coordinates in metres with
trilinear (mip-mapped) filtering, one ``cv2.remap`` per mip level pair, without aliasing on
distant or grazing surfaces.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from service.synthetic.scene import Material

TILE = 256
LEVELS = 4  # mip levels: TILE, TILE/2, TILE/4, TILE/8 texels per tile
_LEVEL_SCALE = np.float32(0.5) ** np.arange(LEVELS, dtype=np.float32)


def srgb_to_linear(color: np.ndarray | list[float]) -> np.ndarray:
    """sRGB values in [0, 1] to linear light (gamma 2.2 approximation), float32."""
    return np.power(np.clip(np.asarray(color, np.float32), 0.0, 1.0), np.float32(2.2))


class NoiseBank:
    """Tileable value-noise fields of TILE x TILE in [0, 1], made once per scene."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.fields = {
            (cx, cy): self._noise(cx, cy)
            for cx, cy in ((4, 4), (8, 8), (16, 16), (32, 32), (64, 64), (4, 64), (64, 4))
        }
        self.fields[(256, 256)] = rng.random((TILE, TILE), dtype=np.float32)
        self.cache: dict[str, np.ndarray] = {}

    def _noise(self, cells_u: int, cells_v: int) -> np.ndarray:
        grid = self.rng.random((cells_v, cells_u), dtype=np.float32)
        pad = 2
        grid = np.pad(grid, pad, mode="wrap")
        fu, fv = TILE // cells_u, TILE // cells_v
        big = cv2.resize(grid, (grid.shape[1] * fu, grid.shape[0] * fv),
                         interpolation=cv2.INTER_CUBIC)  # fmt: skip
        # cv2's resize puts source pixel centres at (i + 0.5) * f - 0.5: crop one period
        return np.ascontiguousarray(big[pad * fv : pad * fv + TILE, pad * fu : pad * fu + TILE])

    def get(self, cells_u: int, cells_v: int | None = None) -> np.ndarray:
        """A randomly shifted copy of the (cells_u, cells_v) field, so reuses differ."""
        f = self.fields[(cells_u, cells_u if cells_v is None else cells_v)]
        du, dv = self.rng.integers(0, TILE, 2)
        return np.roll(f, (int(dv), int(du)), axis=(0, 1))

    def fbm(self, start: int = 4, octaves: int = 4) -> np.ndarray:
        out = np.zeros((TILE, TILE), np.float32)
        amp, total, cells = 1.0, 0.0, start
        for _ in range(octaves):
            out += amp * self.get(min(cells, 64))
            total += amp
            amp *= 0.5
            cells *= 2
        return out / total


def _wrap_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of a tile that wraps around (cv2 has no BORDER_WRAP for filters)."""
    pad = 4
    big = np.pad(image, pad, mode="wrap")
    return cv2.GaussianBlur(big, (0, 0), sigma)[pad:-pad, pad:-pad]


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """a + (b - a) * t per channel; ``a``/``b`` are RGB triples or (..., 3) images."""
    t = np.asarray(t, np.float32)
    a3, b3 = (np.moveaxis(x, -1, 0) if np.ndim(x) == 3 else x for x in (a, b))
    return cv2.merge([np.float32(0) + a3[k] + (b3[k] - a3[k]) * t for k in range(3)])


_V, _U = np.mgrid[0:TILE, 0:TILE].astype(np.float32)
_V.flags.writeable = False
_U.flags.writeable = False


def _coords() -> tuple[np.ndarray, np.ndarray]:
    """Texel column (u) and row (v) indices of a tile, float32, read-only."""
    return _U, _V


def _planks(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, c2 = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    ppm = m.texels_per_m[0]
    n = max(2, round(TILE / (rng.uniform(0.1, 0.22) * ppm)))
    while TILE % n:
        n += 1
    width = TILE // n
    u, v = _coords()
    row = (v // width).astype(np.int32)
    joints = rng.uniform(0, TILE, (n, 2)).astype(np.float32)
    seg = (u >= joints[row, 0]).astype(np.int32) + (u >= joints[row, 1])
    seg = np.where(seg == 2, 0, seg)  # the run after the second joint wraps to the first
    tone = (rng.uniform(0.0, 1.0, (n, 2)) ** 1.5).astype(np.float32)
    bright = rng.uniform(0.88, 1.12, (n, 2)).astype(np.float32)
    grain = nb.get(4, 64) * 0.6 + nb.get(64, 64) * 0.4
    streak = 0.5 + 0.5 * np.sin((v * 0.9 + grain * 25.0) * (2 * math.pi / 7.0))
    color = _lerp(c1, c2, (tone[row, seg] * 0.8 + 0.2 * grain).astype(np.float32))
    shade = bright[row, seg] * (0.9 + 0.12 * streak**3 + 0.06 * nb.get(256))
    gap = (v % width) == 0
    dist_joint = np.min(np.abs(((u[..., None] - joints[row]) + TILE / 2) % TILE - TILE / 2), -1)
    shade = np.where(gap | (dist_joint < 0.5), shade * 0.6, shade).astype(np.float32)
    return color * shade[..., None]


def _tiles(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, grout = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    u, v = _coords()
    n = 2  # tiles per texture side
    size = TILE // n
    gw = max(1.0, 0.004 * m.texels_per_m[0])
    iu, iv = (u // size).astype(np.int32), (v // size).astype(np.int32)
    jitter = rng.uniform(0.9, 1.1, (n, n)).astype(np.float32)
    veins = np.abs(np.sin((u + v * 0.3) * 0.02 + nb.fbm(4, 4) * 12.0))
    marble = rng.random() < 0.4
    tone = jitter[iv, iu] * (0.95 + 0.07 * nb.get(16) + 0.04 * nb.get(256))
    if marble:
        tone = tone * (0.88 + 0.12 * np.clip(veins * 4, 0, 1))
    edge = np.minimum(np.minimum(u % size, size - u % size), np.minimum(v % size, size - v % size))
    color = c1 * tone[..., None]
    bevel = np.clip(edge / (2.5 * gw), 0.0, 1.0)[..., None]
    color = color * (0.8 + 0.2 * bevel)
    return np.where((edge < gw)[..., None], grout * (0.9 + 0.2 * nb.get(256))[..., None], color)


def _carpet(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, c2 = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    fine = _wrap_blur(nb.get(256), 0.6)
    t = 0.5 * nb.get(8) + 0.5 * fine
    return _lerp(c1, c2, t) * (0.75 + 0.5 * fine)[..., None]


def _rug(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, c2 = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    c3 = srgb_to_linear(np.clip(np.asarray(m.colors[0]) * rng.uniform(0.4, 1.6, 3), 0, 1))
    u, v = _coords()
    a, b = np.abs(u - TILE / 2) / (TILE / 2), np.abs(v - TILE / 2) / (TILE / 2)
    motif = np.clip(np.cos((a + b) * math.pi * float(rng.integers(2, 6))) * 2, -1, 1) * 0.5 + 0.5
    motif = _wrap_blur(motif.astype(np.float32), 2.0) * np.float32(rng.uniform(0.2, 0.6))
    band = ((np.maximum(a, b) > 0.86) & (np.maximum(a, b) < 0.92)).astype(np.float32)
    color = _lerp(_lerp(c1, c2, motif), c3, _wrap_blur(band, 1.0) * 0.7)
    fibre = _wrap_blur(nb.get(256), 0.7)
    return color * (0.8 + 0.35 * fibre + 0.1 * nb.get(32))[..., None]


def _tinted(tone: np.ndarray, color: np.ndarray) -> np.ndarray:
    return cv2.merge([tone * color[k] for k in range(3)])


def _paint(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    if "paint" not in nb.cache:
        tone = 0.97 + 0.05 * nb.get(4) + 0.025 * nb.get(64) + 0.015 * nb.get(256)
        nb.cache["paint"] = tone
    return _tinted(nb.cache["paint"], srgb_to_linear(m.colors[0]))


def _wallpaper(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, c2 = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    u, v = _coords()
    k = int(rng.integers(2, 6))
    style = int(rng.integers(3))
    w = 2 * math.pi * k / TILE
    if style == 0:  # stripes
        t = (np.sin(u * w) > rng.uniform(-0.5, 0.5)).astype(np.float32)
    elif style == 1:  # diamonds
        t = ((np.abs(np.sin(u * w / 2)) + np.abs(np.sin(v * w / 2))) > 1.3).astype(np.float32)
    else:  # damask-like blobs on a grid
        t = np.clip((np.cos(u * w) * np.cos(v * w) + 0.35 * np.sin(2 * u * w) - 0.3) * 4, 0, 1)
    t = _wrap_blur(t.astype(np.float32), 1.0)
    return _lerp(c1, c2, t) * (0.97 + 0.05 * nb.get(32))[..., None]


def _wood(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, c2 = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    _, v = _coords()
    grain = nb.get(4, 64)
    rings = 0.5 + 0.5 * np.sin((v + grain * 40.0 + nb.get(4) * 30) * (2 * math.pi / 11.0))
    t = 0.6 * rings**2 + 0.4 * grain
    return _lerp(c1, c2, t) * (0.93 + 0.1 * nb.get(256))[..., None]


def _fabric(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, c2 = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    u, v = _coords()
    weave = 0.5 + 0.25 * (np.sin(u * 1.6) + np.sin(v * 1.6))
    t = 0.6 * nb.get(16) + 0.4 * nb.get(256)
    return _lerp(c1, c2, t) * (0.85 + 0.2 * weave)[..., None]


def _metal(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    if "metal" not in nb.cache:
        nb.cache["metal"] = 0.9 + 0.15 * nb.get(64, 4) + 0.05 * nb.get(256)
    return _tinted(nb.cache["metal"], srgb_to_linear(m.colors[0]))


def _door(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1 = srgb_to_linear(m.colors[0])
    u, v = _coords()
    rows = int(rng.integers(1, 4))
    margin = TILE * 0.12
    inner_v = (v - margin) / (TILE - 2 * margin) * rows
    in_panel = (u > margin) & (u < TILE - margin) & (inner_v > 0) & (inner_v < rows)
    gap = in_panel & ((inner_v % 1.0) > 0.06) & ((inner_v % 1.0) < 0.94)
    edge = np.minimum(np.minimum(u - margin, TILE - margin - u), 12.0)
    groove = gap & (edge < 5.0)
    tone = 0.96 + 0.06 * nb.get(4, 64) + 0.02 * nb.get(256)
    tone = np.where(groove, tone * 0.7, np.where(gap, tone * 0.97, tone))
    return c1 * tone[..., None]


def _glass(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    frame = srgb_to_linear(m.colors[0]) * 0.06
    bars_u, bars_v = (int(b) for b in m.colors[1][:2])
    u, v = _coords()
    horizon = float(rng.uniform(0.15, 0.5)) * TILE
    sky = _lerp(np.array([0.85, 0.9, 1.0], np.float32), np.array([0.6, 0.75, 1.0], np.float32),
                np.clip((v - horizon) / TILE, 0, 1))  # fmt: skip
    ground_noise = nb.fbm(4, 3)
    skyline = horizon + (ground_noise[0] - 0.4) * TILE * 0.4
    view_low = np.array([0.12, 0.16, 0.1], np.float32) * (0.6 + 0.8 * nb.get(16))[..., None]
    color = np.where((v < skyline[None, :])[..., None], view_low, sky)
    half = max(2.0, TILE * 0.018)
    is_bar = np.zeros((TILE, TILE), bool)
    for k in range(1, bars_u):
        is_bar |= np.abs(u - k * TILE / bars_u) < half
    for k in range(1, bars_v):
        is_bar |= np.abs(v - k * TILE / bars_v) < half
    is_bar |= (u < half * 2) | (u > TILE - half * 2) | (v < half * 2) | (v > TILE - half * 2)
    return np.where(is_bar[..., None], frame, color)


def _lamp(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    return np.broadcast_to(srgb_to_linear(m.colors[0]), (TILE, TILE, 3)).copy()


def _books(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    u, v = _coords()
    edges = np.cumsum(rng.uniform(6, 18, 40))
    idx = np.minimum(np.searchsorted(edges, u[0]), 39)
    palette = srgb_to_linear(rng.uniform(0.1, 0.85, (40, 3)) * rng.uniform(0.5, 1, (40, 1)))
    color = palette[idx][None, :, :] * np.ones((TILE, 1, 1), np.float32)
    band = (np.abs(v - float(rng.uniform(60, 200))) < 6)[..., None]
    return np.where(band, color * 1.5 + 0.05, color) * (0.9 + 0.1 * nb.get(256))[..., None]


def _radiator(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1 = srgb_to_linear(m.colors[0])
    u, _ = _coords()
    return c1 * (0.6 + 0.4 * np.sin(u * (2 * math.pi * 8 / TILE)) ** 2)[..., None]


def _grass(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, c2 = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    t = np.clip((nb.fbm(4, 3) - 0.45) * 2.5, 0, 1)
    blades = nb.get(256)
    return _lerp(c1, c2, t) * (0.55 + 0.8 * blades * nb.get(64))[..., None]


def _asphalt(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1 = srgb_to_linear(m.colors[0])
    return c1 * (0.75 + 0.3 * nb.get(256) + 0.2 * nb.get(8))[..., None]


def _facade(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    wall, glass = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    u, v = _coords()
    wu = float(rng.uniform(0.2, 0.35)) * TILE
    v0, v1 = float(rng.uniform(0.2, 0.35)) * TILE, float(rng.uniform(0.75, 0.9)) * TILE
    in_win = (np.abs(u - TILE / 2) < wu) & (v > v0) & (v < v1)
    frame = in_win & ((np.abs(np.abs(u - TILE / 2) - wu) < 4) | (v - v0 < 4) | (v1 - v < 4))
    glass_col = (
        glass * (0.7 + 0.6 * ((v - v0) / TILE))[..., None] * (0.9 + 0.2 * nb.get(4))[..., None]
    )
    wall_col = wall * (0.9 + 0.1 * nb.get(32) + 0.05 * nb.get(256))[..., None]
    sill = (np.abs(u - TILE / 2) < wu + 6) & (v < v0) & (v > v0 - 6)
    color = np.where(in_win[..., None], glass_col, wall_col)
    color = np.where(frame[..., None], wall * 1.2 + 0.05, color)
    return np.where(sill[..., None], wall * 0.7, color)


def _bark(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1 = srgb_to_linear(m.colors[0])
    return c1 * (0.5 + 0.5 * nb.get(64, 4) + 0.3 * nb.get(256))[..., None]


def _leaves(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1, c2 = srgb_to_linear(m.colors[0]), srgb_to_linear(m.colors[1])
    clumps = np.clip((nb.get(32) * 0.6 + nb.get(64) * 0.4 - 0.3) * 2.0, 0, 1)
    return _lerp(c1 * 0.4, c2 * 1.2, clumps) * (0.7 + 0.5 * nb.get(256))[..., None]


def _concrete(m: Material, nb: NoiseBank, rng: np.random.Generator) -> np.ndarray:
    c1 = srgb_to_linear(m.colors[0])
    return c1 * (0.85 + 0.15 * nb.fbm(4, 4) + 0.1 * nb.get(256))[..., None]


RECIPES = {
    "planks": _planks, "tiles": _tiles, "carpet": _carpet, "rug": _rug, "paint": _paint,
    "wallpaper": _wallpaper, "wood": _wood, "fabric": _fabric, "metal": _metal, "door": _door,
    "glass": _glass, "lamp": _lamp, "books": _books, "radiator": _radiator, "grass": _grass,
    "asphalt": _asphalt, "facade": _facade, "bark": _bark, "leaves": _leaves,
    "concrete": _concrete,
}  # fmt: skip


def make_texture(material: Material, bank: NoiseBank) -> np.ndarray:
    """The TILE x TILE x 3 linear-RGB float32 tile of ``material``."""
    rng = np.random.default_rng(material.variant)
    tile = RECIPES[material.kind](material, bank, rng)
    return np.clip(tile, 0.0, 1.0).astype(np.float32)


def _pack(tiles: np.ndarray, cols: int) -> np.ndarray:
    """Tiles (n, t, t, 3) with a one-texel wrap border, in a grid of ``cols`` columns."""
    n, t = tiles.shape[:2]
    rows = math.ceil(n / cols)
    padded = np.zeros((rows * cols, t + 2, t + 2, 3), tiles.dtype)
    padded[:n, 1:-1, 1:-1] = tiles
    padded[:n, 0, 1:-1], padded[:n, -1, 1:-1] = tiles[:, -1], tiles[:, 0]
    padded[:, :, 0], padded[:, :, -1] = padded[:, :, -2], padded[:, :, 1]
    grid = padded.reshape(rows, cols, t + 2, t + 2, 3).transpose(0, 2, 1, 3, 4)
    return grid.reshape(rows * (t + 2), cols * (t + 2), 3)


class Atlas:
    """All of a scene's material tiles and their mip levels, packed in one image.

    Each tile of each level is stored with a one-texel wrap-around border, so that bilinear
    lookups tile seamlessly; level ``k`` tiles are TILE / 2**k texels wide.
    """

    def __init__(self, materials: list[Material], rng: np.random.Generator) -> None:
        bank = NoiseBank(rng)
        self.bank = bank
        # sRGB-like encoding (gamma 2): 8 bits per channel keep dark tones smooth
        stack = np.stack([make_texture(m, bank) for m in materials])
        stack = (np.sqrt(stack) * np.float32(255.0) + np.float32(0.5)).astype(np.uint8)
        n = len(materials)
        cols = max(1, math.ceil(math.sqrt(n)))
        levels, x0 = [], 0
        self.origin_x = np.zeros((LEVELS, n), np.float32)
        self.origin_y = np.zeros((LEVELS, n), np.float32)
        index = np.arange(n)
        for k in range(LEVELS):
            if k:
                t = stack.shape[1]
                mosaic = stack.reshape(n * t, t, 3)
                stack = cv2.resize(mosaic, (t // 2, n * t // 2), interpolation=cv2.INTER_AREA)
                stack = stack.reshape(n, t // 2, t // 2, 3)
            w = stack.shape[1] + 2
            levels.append(_pack(stack, cols))
            self.origin_x[k] = x0 + (index % cols) * w + 0.5
            self.origin_y[k] = (index // cols) * w + 0.5
            x0 += levels[-1].shape[1]
        image = np.zeros((levels[0].shape[0], x0, 3), np.uint8)
        x0 = 0
        for level in levels:
            image[: level.shape[0], x0 : x0 + level.shape[1]] = level
            x0 += level.shape[1]
        self.image = image
        self.count = n

    def sample(
        self, material: np.ndarray, tu: np.ndarray, tv: np.ndarray, texels: np.ndarray
    ) -> np.ndarray:
        """Linear RGB (H, W, 3) float32 of ``material`` (H, W) at texel coordinates
        (``tu``, ``tv``) of level 0; ``texels``, a pixel's footprint in texels, picks the mip
        level. Between two levels the choice is dithered per pixel (stochastic trilinear
        filtering, one bilinear lookup per pixel)."""
        h, w = material.shape
        dither = np.tile(_BAYER, (-(-h // 4), -(-w // 4)))[:h, :w]
        level = np.log2(np.maximum(texels, np.float32(1.0))) + dither
        np.minimum(level, np.float32(LEVELS - 1), out=level)
        low = level.astype(np.intp)
        inv = np.float32(1.0 / TILE)
        wu = tu - np.floor(tu * inv) * np.float32(TILE)  # in [0, TILE)
        wv = tv - np.floor(tv * inv) * np.float32(TILE)
        scale = np.take(_LEVEL_SCALE, low)
        at = low * self.count + material
        mx = wu * scale + np.take(self.origin_x.ravel(), at)
        my = wv * scale + np.take(self.origin_y.ravel(), at)
        got = cv2.remap(self.image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        got = got.astype(np.float32)
        got *= got
        got *= np.float32(1.0 / 255.0**2)
        return got


# 4x4 ordered dither in [0, 1)
_BAYER = (
    np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]], np.float32) + 0.5
) / 16.0
