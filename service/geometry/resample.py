"""Equirectangular resampling: rotating panoramas and depth maps, out(d) = I(R^T d).

Frame, pixel centres and the meaning of R: ``service.geometry.sphere``. Samples wrap across the
+-180 degree seam and continue across a pole on the opposite meridian (``pad_for_sampling``).
The source coordinates of each output pixel are computed block of rows by block of rows on a
thread pool and resampled by ``cv2.remap`` while they are still in cache.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from service.geometry.sphere import check_rotation, latitudes, longitudes

Interpolation = Literal["nearest", "bilinear", "bicubic", "lanczos"]
SUPPORTED_DTYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32))


_CV2_INTERPOLATION = {
    "nearest": cv2.INTER_NEAREST,
    "bilinear": cv2.INTER_LINEAR,
    "bicubic": cv2.INTER_CUBIC,
    "lanczos": cv2.INTER_LANCZOS4,
}
KERNEL_REACH = {"nearest": 1, "bilinear": 1, "bicubic": 2, "lanczos": 4}
"""Source pixels each side of a sample that an interpolation kernel reads."""
_YAW_TOLERANCE = 1e-9
_MAP_CHUNK_PIXELS = 1 << 19  # pixels per block, sized so that temporaries stay in cache
_INT16_LIMIT = 32767  # cv2's fixed-point maps hold int16 pixel coordinates


def resolve_threads(threads: int) -> int:
    """Threads for one resampling call: ``threads``, or with 0 all cores (up to 8)."""
    if threads < 0:
        raise ValueError(f"threads must be >= 0. Got {threads}.")
    return threads or max(1, min(os.cpu_count() or 1, 8))


def _for_each_block(
    fill: Callable[[slice], object], blocks: list[slice], threads: int
) -> list[object]:
    """``fill(block)`` for every block, on ``threads`` threads made for this call (NumPy and
    OpenCV release the GIL); in this thread when one is enough."""
    if threads <= 1 or len(blocks) <= 1:
        return [fill(block) for block in blocks]
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="upright360-map") as pool:
        return list(pool.map(fill, blocks))


def check_equirect(image: np.ndarray, name: str = "image") -> None:
    """Raise ``ValueError`` unless ``image`` is an H x 2H panorama the core can resample.

    Accepted: shape (H, W) or (H, W, C) with C in 1..4, W = 2H, H >= 2, dtype uint8,
    uint16 or float32.
    """
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name} must be a numpy array. Got {type(image).__name__}.")
    if image.ndim not in (2, 3) or (image.ndim == 3 and not 1 <= image.shape[2] <= 4):
        raise ValueError(f"{name} must be (H, W) or (H, W, 1..4). Got shape {image.shape}.")
    height, width = image.shape[:2]
    if height < 2 or width != 2 * height:
        raise ValueError(
            f"{name} must be equirectangular, W = 2H and H >= 2. Got {width}x{height} (WxH)."
        )
    if image.dtype not in SUPPORTED_DTYPES:
        raise ValueError(f"{name} dtype must be uint8, uint16 or float32. Got {image.dtype}.")


def _out_shape(image: np.ndarray, out_hw: tuple[int, int] | None) -> tuple[int, int]:
    if out_hw is None:
        return image.shape[0], image.shape[1]
    height, width = int(out_hw[0]), int(out_hw[1])
    if height < 1 or width < 1:
        raise ValueError(f"out_hw must be positive. Got {out_hw}.")
    return height, width


def yaw_shift_columns(rotation: np.ndarray, width: int) -> int | None:
    """Columns ``s`` with ``rotate(I, rotation) == np.roll(I, s, axis=1)``, or None.

    A rotation about z by a multiple of 2*pi/W is a circular column shift: out(d) = I(R^T d)
    reads each output column ``u`` from column ``u - s`` with ``s = -angle * W / (2*pi)``.
    """
    r = np.asarray(rotation, dtype=np.float64)
    if abs(r[2, 2] - 1.0) > _YAW_TOLERANCE or np.abs(r[:2, 2]).max() > _YAW_TOLERANCE:
        return None
    columns = -math.atan2(r[1, 0], r[0, 0]) * width / (2.0 * math.pi)
    nearest = round(columns)
    if abs(columns - nearest) > 1e-6:
        return None
    return int(nearest) % width


def pad_for_sampling(image: np.ndarray, pad: int) -> np.ndarray:
    """``image`` padded by ``pad`` pixels so that samples wrap across the seam and the poles.

    Columns wrap around longitude. A row above the top continues on the opposite meridian:
    padded row ``-1 - k`` is row ``k`` shifted by W/2 (likewise at the bottom).
    """
    height, width = image.shape[:2]
    padded = np.empty((height + 2 * pad, width + 2 * pad, *image.shape[2:]), image.dtype)
    padded[pad : pad + height, pad : pad + width] = image
    padded[:pad, pad : pad + width] = np.roll(image[pad - 1 :: -1], width // 2, axis=1)
    padded[pad + height :, pad : pad + width] = np.roll(image[: -pad - 1 : -1], width // 2, axis=1)
    padded[:, :pad] = padded[:, width : width + pad]
    padded[:, pad + width :] = padded[:, pad : 2 * pad]
    return padded


def _map_rows(
    q: np.ndarray, phi_rows: np.ndarray, in_hw: tuple[int, int], out_w: int, pad: int
) -> tuple[np.ndarray, np.ndarray]:
    """Source (column, row) for the output rows at latitudes ``phi_rows``, float32 each.

    Source direction s = q @ d(lam, phi) = cos(phi) * (q0 cos(lam) - q1 sin(lam)) + q2 sin(phi),
    with q0, q1, q2 the columns of q = R^T: separable in (lat, lon), so each component is one
    broadcast multiply-add; the pixels from ``direction_pixels`` (0.05 pixel at 4096 columns,
    below the 1/32-pixel steps of the fixed-point maps).
    """
    lam = longitudes(out_w)
    cos_lam, sin_lam = np.cos(lam), np.sin(lam)
    cos_phi = np.cos(phi_rows).astype(np.float32)[:, None]
    sin_phi = np.sin(phi_rows).astype(np.float32)[:, None]
    components = []
    for k, sign in ((0, -1.0), (1, 1.0), (2, 1.0)):  # -x, y, z
        column_term = (sign * (q[k, 0] * cos_lam - q[k, 1] * sin_lam)).astype(np.float32)
        component = np.multiply(cos_phi, column_term[None, :])
        component += np.float32(sign * q[k, 2]) * sin_phi
        components.append(component)
    return direction_pixels(*components, in_hw, pad)


def direction_pixels(
    minus_x: np.ndarray, y: np.ndarray, z: np.ndarray, in_hw: tuple[int, int], pad: int
) -> tuple[np.ndarray, np.ndarray]:
    """Source (column, row), float32, of directions given by their components -x, y and z
    (float32 arrays of one shape) in an ``in_hw`` panorama padded by ``pad``: the longitude
    plus pi is the angle of (-x, y), in [0, 2 pi), the colatitude the angle of
    (z, hypot(x, y)), in [0, pi], accurate at the poles (OpenCV's SIMD ``phase`` and
    ``magnitude``, within 0.01 degrees)."""
    in_h, in_w = in_hw
    map_u = cv2.phase(minus_x, y)  # source longitude + pi
    map_u *= np.float32(in_w / (2.0 * np.pi))
    map_u += np.float32(pad - 0.5)
    map_v = cv2.phase(z, cv2.magnitude(minus_x, y))  # source colatitude
    map_v *= np.float32(in_h / np.pi)
    map_v += np.float32(pad - 0.5)
    return map_u, map_v


def _row_blocks(out_hw: tuple[int, int], threads: int) -> list[slice]:
    """Output row blocks, at least one per thread, sized so that their temporaries stay in
    cache."""
    out_h, out_w = out_hw
    count = min(out_h, max(threads, out_h * out_w // _MAP_CHUNK_PIXELS))
    bounds = np.linspace(0, out_h, count + 1).astype(int)
    return [slice(a, b) for a, b in itertools.pairwise(bounds) if b > a]


def sampling_map(
    rotation: np.ndarray,
    in_hw: tuple[int, int],
    out_hw: tuple[int, int],
    pad: int = 0,
    threads: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Source (column, row) of every output pixel of out(d) = I(R^T d), float32 (H_out, W_out).

    Coordinates are in pixels of the source padded by ``pad`` (see ``pad_for_sampling``).
    Blocks of rows are computed on ``threads`` threads (0: all cores).
    """
    q = check_rotation(rotation).T
    phi = latitudes(out_hw[0])
    threads = resolve_threads(threads)
    blocks = _row_blocks(out_hw, threads)
    parts = _for_each_block(
        lambda rows: _map_rows(q, phi[rows], in_hw, out_hw[1], pad), blocks, threads
    )
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def remap(padded: np.ndarray, maps: tuple[np.ndarray, np.ndarray | None], flag: int) -> np.ndarray:
    out = cv2.remap(padded, maps[0], maps[1], flag, borderMode=cv2.BORDER_REPLICATE)
    if padded.ndim == 3 and out.ndim == 2:
        out = out[:, :, None]
    return out


def interpolation_flag(interpolation: str) -> int:
    """OpenCV's flag for an ``Interpolation`` name; ``ValueError`` for any other."""
    if interpolation not in _CV2_INTERPOLATION:
        raise ValueError(
            f"interpolation must be one of {sorted(_CV2_INTERPOLATION)}. Got {interpolation!r}."
        )
    return _CV2_INTERPOLATION[interpolation]


def _sample_blocks(
    rotation: np.ndarray,
    in_hw: tuple[int, int],
    out: np.ndarray,
    pad: int,
    sample: Callable[[tuple[np.ndarray, np.ndarray]], np.ndarray],
    threads: int,
) -> np.ndarray:
    """Fill ``out`` block of rows by block of rows on ``threads`` threads: ``sample(maps)``
    gets the block's float32 source (column, row) maps while they are still in cache, so the
    full-size map is never materialised."""
    q = rotation.T
    out_hw = out.shape[:2]
    phi = latitudes(out_hw[0])

    def fill(rows: slice) -> None:
        out[rows] = sample(_map_rows(q, phi[rows], in_hw, out_hw[1], pad))

    threads = resolve_threads(threads)
    _for_each_block(fill, _row_blocks(out_hw, threads), threads)
    return out


def _rotate_blocks(
    padded: np.ndarray,
    rotation: np.ndarray,
    in_hw: tuple[int, int],
    out_hw: tuple[int, int],
    pad: int,
    flag: int,
    threads: int,
) -> np.ndarray:
    """Map and remap ``padded`` block by block (``_sample_blocks``)."""
    # cv2 quantises float maps to 1/32 pixel for integer images anyway; doing it per block
    # is faster. Float images keep float maps, which cv2 interpolates exactly.
    fixed_point = padded.dtype != np.float32 and max(padded.shape[:2]) < _INT16_LIMIT

    def sample(maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        if fixed_point:
            maps = cv2.convertMaps(*maps, cv2.CV_16SC2, nninterpolation=flag == cv2.INTER_NEAREST)
        return remap(padded, maps, flag)

    out = np.empty((*out_hw, *padded.shape[2:]), padded.dtype)
    return _sample_blocks(rotation, in_hw, out, pad, sample, threads)


def rotate(
    image: np.ndarray,
    rotation: np.ndarray,
    out_hw: tuple[int, int] | None = None,
    interpolation: Interpolation = "bilinear",
    threads: int = 1,
) -> np.ndarray:
    """Rotate an equirectangular image: out(d) = image(R^T d) for every output direction d.

    ``image``: (H, 2H) or (H, 2H, 1..4), uint8/uint16/float32; the result has the same dtype
    and channels, size ``out_hw`` = (H_out, W_out) (default: the input's). Longitude wraps and
    samples across a pole continue on the opposite meridian. A rotation about z by a multiple
    of 2*pi/W with an unchanged size is an exact column shift. Bicubic and Lanczos results of
    float images are clipped to the input's range (the kernels overshoot). ``threads``: for
    this call (0: all cores); the result does not depend on it.
    """
    check_equirect(image)
    rotation = check_rotation(rotation)
    flag = interpolation_flag(interpolation)
    out_h, out_w = _out_shape(image, out_hw)
    if (out_h, out_w) == image.shape[:2]:
        shift = yaw_shift_columns(rotation, image.shape[1])
        if shift is not None:
            return np.roll(image, shift, axis=1)
    pad = KERNEL_REACH[interpolation]
    out = _rotate_blocks(
        pad_for_sampling(image, pad),
        rotation,
        image.shape[:2],
        (out_h, out_w),
        pad,
        flag,
        threads,
    )
    if image.dtype == np.float32 and interpolation in ("bicubic", "lanczos"):
        np.clip(out, image.min(), image.max(), out=out)
    return out


@dataclass(frozen=True)
class RotationMaps:
    """The source maps of out(d) = I(R^T d) for sources of one size, made once and applied to
    any number of them (``rotation_maps``): the frames of a video, whose rotation changes
    little from one frame to the next, or the planes of one frame that share a size."""

    maps: tuple[np.ndarray, np.ndarray | None]
    in_hw: tuple[int, int]
    pad: int
    flag: int

    def apply(self, image: np.ndarray) -> np.ndarray:
        """``image`` (H, W) or (H, W, C), uint8, uint16 or float32, of the maps' source size,
        rotated; ``ValueError`` for another size."""
        if image.shape[:2] != self.in_hw:
            raise ValueError(f"these maps rotate {self.in_hw} images. Got {image.shape[:2]}.")
        return remap(pad_for_sampling(image, self.pad), self.maps, self.flag)


def rotation_maps(
    rotation: np.ndarray,
    in_hw: tuple[int, int],
    interpolation: Interpolation = "bilinear",
    threads: int = 1,
) -> RotationMaps:
    """The maps that rotate sources of ``in_hw`` (rows, columns) by ``rotation`` at their own
    size, as ``rotate`` does. The grid of longitudes and latitudes need not be 2:1: a chroma
    plane subsampled in longitude only (4:2:2) is rotated as the sphere it samples. The maps
    are OpenCV's fixed-point ones (1/32 pixel, what ``rotate`` uses for integer images) where
    the size allows."""
    height, width = int(in_hw[0]), int(in_hw[1])
    if height < 2 or width < 2 or width % 2:
        raise ValueError(f"a source needs H, W >= 2 and W even. Got {width}x{height} (WxH).")
    flag = interpolation_flag(interpolation)
    pad = KERNEL_REACH[interpolation]
    map_u, map_v = sampling_map(
        check_rotation(rotation), (height, width), (height, width), pad, threads
    )
    maps: tuple[np.ndarray, np.ndarray | None] = (map_u, map_v)
    if max(height, width) + 2 * pad < _INT16_LIMIT:
        maps = cv2.convertMaps(
            map_u, map_v, cv2.CV_16SC2, nninterpolation=flag == cv2.INTER_NEAREST
        )
    return RotationMaps(maps, (height, width), pad, flag)


def rotate_depth(
    depth: np.ndarray,
    rotation: np.ndarray,
    out_hw: tuple[int, int] | None = None,
    max_relative_step: float = 0.05,
    threads: int = 1,
) -> np.ndarray:
    """Depth-safe rotation of a depth map (H, 2H) float32, metres along the ray, 0 = invalid.

    Each output pixel is bilinear where its four source neighbours are all valid and lie on one
    surface (max/min <= 1 + ``max_relative_step``), and the nearest source value otherwise. So
    no value is ever interpolated across a depth edge (no flying pixels), invalid pixels never
    bleed into valid ones, and a yaw by whole columns is an exact shift. Depth values are moved
    between pixels, never changed by the rotation itself. ``threads`` as in ``rotate``.
    """
    check_equirect(depth, "depth")
    if depth.ndim == 3:
        if depth.shape[2] != 1:
            raise ValueError(f"depth must have one channel. Got shape {depth.shape}.")
        depth = depth[:, :, 0]
    if depth.dtype != np.float32:
        raise ValueError(f"depth must be float32 metres. Got {depth.dtype}.")
    if not np.all(np.isfinite(depth)) or depth.min() < 0:
        raise ValueError("depth must be finite and >= 0 (0 marks invalid pixels).")
    rotation = check_rotation(rotation)
    out_h, out_w = _out_shape(depth, out_hw)
    if (out_h, out_w) == depth.shape:
        shift = yaw_shift_columns(rotation, depth.shape[1])
        if shift is not None:
            return np.roll(depth, shift, axis=1)
    padded = pad_for_sampling(depth, 1)
    block = np.ones((2, 2), np.uint8)
    # Whether the 2x2 block whose top-left pixel is a sample's floor is one valid surface: a
    # property of the source pixel, computed once at the source's size.
    block_min = cv2.erode(padded, block, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
    block_max = cv2.dilate(padded, block, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
    smooth_block = (block_min > 0) & (block_max <= block_min * np.float32(1.0 + max_relative_step))
    smooth_block = smooth_block.astype(np.uint8)

    def sample(maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        corner_maps = (maps[0] - np.float32(0.5), maps[1] - np.float32(0.5))
        rough = remap(smooth_block, corner_maps, cv2.INTER_NEAREST) == 0
        out = remap(padded, maps, cv2.INTER_LINEAR)
        out[rough] = remap(padded, maps, cv2.INTER_NEAREST)[rough]
        return out

    out = np.empty((out_h, out_w), np.float32)
    return _sample_blocks(rotation, depth.shape, out, 1, sample, threads)
