"""The rotation core: sphere conventions and equirectangular resampling.

This module is the only place where the conventions of ``CONVENTIONS.md`` are written down;
every other module imports them from here.

Frame and pixels (H rows, W = 2H columns, pixel centres at half-integers)::

    column u -> longitude lam = 2*pi*(u + 0.5)/W - pi      (-pi .. pi, left to right)
    row    r -> latitude  phi = pi/2 - pi*(r + 0.5)/H      (+pi/2 top .. -pi/2 bottom)
    d(lam, phi) = (cos(phi)*cos(lam), -cos(phi)*sin(lam), sin(phi))

x looks at the image centre, y to the viewer's left, z up. The upright vector ``v`` of an image
is the unit direction, in its frame, that points to the world's up. ``Q(v)`` is the rotation of
smallest angle with ``Q(v) @ v = (0, 0, 1)``; aligning is ``aligned(d) = I(Q(v)^T d)``, which is
``rotate(I, Q(v))``. Angles are in degrees at the public interface unless a name says radians.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Literal

import cv2
import numpy as np

Interpolation = Literal["nearest", "bilinear", "bicubic", "lanczos"]

UP = np.array([0.0, 0.0, 1.0])
SUPPORTED_DTYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32))

_CV2_INTERPOLATION = {
    "nearest": cv2.INTER_NEAREST,
    "bilinear": cv2.INTER_LINEAR,
    "bicubic": cv2.INTER_CUBIC,
    "lanczos": cv2.INTER_LANCZOS4,
}
# Source pixels each side of a sample that an interpolation kernel reads.
_KERNEL_REACH = {"nearest": 1, "bilinear": 1, "bicubic": 2, "lanczos": 4}
_YAW_TOLERANCE = 1e-9
_MAP_CHUNK_PIXELS = 1 << 19  # rows per task sized so that temporaries stay in cache
_INT16_LIMIT = 32767  # cv2's fixed-point maps hold int16 pixel coordinates


def _all_cores() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


_map_threads = _all_cores()
_map_pool = ThreadPoolExecutor(max_workers=_map_threads, thread_name_prefix="upright360-map")


def set_image_threads(count: int) -> None:
    """Threads that one resampling call (and OpenCV inside it) may use; 0: all cores, up to 8.

    The default is all cores, the fastest for one image at a time. A server that already
    computes several requests at once gains nothing from more and sets 1.
    """
    global _map_threads, _map_pool
    count = count or _all_cores()
    if count != _map_threads:
        _map_pool.shutdown(wait=True)
        _map_threads = count
        _map_pool = ThreadPoolExecutor(max_workers=count, thread_name_prefix="upright360-map")
    cv2.setNumThreads(count)


# --------------------------------------------------------------------------------------------
# Pixels, angles and directions
# --------------------------------------------------------------------------------------------


def longitudes(width: int) -> np.ndarray:
    """Longitude in radians of each column centre, shape (width,), in (-pi, pi)."""
    return 2.0 * np.pi * (np.arange(width) + 0.5) / width - np.pi


def latitudes(height: int) -> np.ndarray:
    """Latitude in radians of each row centre, shape (height,), from +pi/2 (top) down."""
    return np.pi / 2.0 - np.pi * (np.arange(height) + 0.5) / height


def pixel_to_lonlat(
    u: np.ndarray | float, r: np.ndarray | float, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """Column ``u`` and row ``r`` (pixel units, centres at integers) to (lon, lat) radians."""
    lam = 2.0 * np.pi * (np.asarray(u, dtype=np.float64) + 0.5) / width - np.pi
    phi = np.pi / 2.0 - np.pi * (np.asarray(r, dtype=np.float64) + 0.5) / height
    return lam, phi


def lonlat_to_pixel(
    lam: np.ndarray | float, phi: np.ndarray | float, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """(lon, lat) radians to fractional (column, row); the inverse of ``pixel_to_lonlat``."""
    u = (np.asarray(lam, dtype=np.float64) + np.pi) * width / (2.0 * np.pi) - 0.5
    r = (np.pi / 2.0 - np.asarray(phi, dtype=np.float64)) * height / np.pi - 0.5
    return u, r


def lonlat_to_direction(lam: np.ndarray | float, phi: np.ndarray | float) -> np.ndarray:
    """Unit directions, shape (..., 3), of longitudes and latitudes in radians."""
    lam = np.asarray(lam, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    cos_phi = np.cos(phi)
    return np.stack([cos_phi * np.cos(lam), -cos_phi * np.sin(lam), np.sin(phi)], axis=-1)


def direction_to_lonlat(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lon, lat) radians of directions of shape (..., 3); they need not be unit length."""
    d = np.asarray(d, dtype=np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.arctan2(-y, x), np.arctan2(z, np.hypot(x, y))


def equirect_directions(height: int, width: int) -> np.ndarray:
    """Unit direction of every pixel centre of an H x W panorama, shape (H, W, 3), float64."""
    lam, phi = np.meshgrid(longitudes(width), latitudes(height))
    return lonlat_to_direction(lam, phi)


# --------------------------------------------------------------------------------------------
# Upright vectors, rotations, angles
# --------------------------------------------------------------------------------------------


def as_unit_vector(v: np.ndarray | list[float] | tuple[float, ...]) -> np.ndarray:
    """``v`` as a float64 unit 3-vector; ``ValueError`` for a wrong shape, NaN/inf or zero."""
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"an upright vector has 3 components. Got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"an upright vector must be finite. Got {arr.tolist()}.")
    norm = float(np.linalg.norm(arr))
    if norm < 1e-12:
        raise ValueError(f"an upright vector must not be zero. Got {arr.tolist()}.")
    return arr / norm


def axis_angle_matrix(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rotation matrix of ``angle_rad`` radians about ``axis`` (right hand; normalised here)."""
    a = as_unit_vector(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1.0 - math.cos(angle_rad)) * (k @ k)


def yaw_matrix(angle_rad: float) -> np.ndarray:
    """Rotation about +z by ``angle_rad`` radians; ``rotate(I, yaw_matrix(a))`` shifts columns."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def align_rotation(v: np.ndarray | list[float] | tuple[float, ...]) -> np.ndarray:
    """Q(v): the rotation of smallest angle with ``Q(v) @ v = (0, 0, 1)``, shape (3, 3).

    The axis is v x z; for v = (0, 0, -1) it is the 180 degree turn about x, diag(1, -1, -1).
    """
    v = as_unit_vector(v)
    axis = np.cross(v, UP)
    sin_angle = float(np.linalg.norm(axis))
    cos_angle = float(v[2])
    if sin_angle < 1e-15:
        return np.eye(3) if cos_angle > 0 else np.diag([1.0, -1.0, -1.0])
    return axis_angle_matrix(axis, math.atan2(sin_angle, cos_angle))


def tilt_deg(v: np.ndarray | list[float] | tuple[float, ...]) -> float:
    """Tilt in degrees: the angle between ``v`` and (0, 0, 1)."""
    return angular_error_deg(as_unit_vector(v), UP)


def pitch_roll_to_vector(pitch_deg: float, roll_deg: float) -> np.ndarray:
    """v(pitch, roll) = (sin p, -sin r cos p, cos r cos p), angles in degrees."""
    p, r = math.radians(pitch_deg), math.radians(roll_deg)
    return np.array([math.sin(p), -math.sin(r) * math.cos(p), math.cos(r) * math.cos(p)])


def vector_to_pitch_roll(v: np.ndarray | list[float] | tuple[float, ...]) -> tuple[float, float]:
    """(pitch, roll) in degrees: pitch in [-90, 90], roll in (-180, 180]."""
    x, y, z = as_unit_vector(v)
    roll = math.degrees(math.atan2(-y, z))
    if roll == -180.0:
        roll = 180.0
    return math.degrees(math.atan2(x, math.hypot(y, z))), roll


def fibonacci_upright_vectors(n: int) -> np.ndarray:
    """``n`` unit vectors spread almost evenly over the sphere (Fibonacci lattice), (n, 3).

    z runs from 1 - 1/n down to -1 + 1/n, so every tilt in [0, 180] degrees is equally
    represented: the paper's balanced training and test poses.
    """
    if n < 1:
        raise ValueError(f"n must be at least 1. Got {n}.")
    i = np.arange(n, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / n
    azimuth = i * math.pi * (3.0 - math.sqrt(5.0))
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.stack([rho * np.cos(azimuth), rho * np.sin(azimuth), z], axis=-1)


def angular_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray | float:
    """Angle in degrees between vectors ``a`` and ``b`` of shape (..., 3), in [0, 180].

    Computed as atan2(|a x b|, a . b), which stays accurate for tiny and near-180 angles.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))
    return float(angle) if np.ndim(angle) == 0 else angle


# --------------------------------------------------------------------------------------------
# Resampling
# --------------------------------------------------------------------------------------------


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


def _check_rotation(rotation: np.ndarray) -> np.ndarray:
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise ValueError(f"rotation must be a finite 3x3 matrix. Got shape {r.shape}.")
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise ValueError("rotation must be a proper rotation matrix (orthonormal, det +1).")
    return r


def _out_shape(image: np.ndarray, out_hw: tuple[int, int] | None) -> tuple[int, int]:
    if out_hw is None:
        return image.shape[0], image.shape[1]
    height, width = int(out_hw[0]), int(out_hw[1])
    if height < 1 or width < 1:
        raise ValueError(f"out_hw must be positive. Got {out_hw}.")
    return height, width


def column_shift_rotation(shift: int, width: int) -> np.ndarray:
    """The rotation R with ``rotate(I, R) == np.roll(I, shift, axis=1)`` for W = ``width``.

    An up vector v of I becomes ``R @ v`` in the shifted image.
    """
    return yaw_matrix(-2.0 * math.pi * shift / width)


MIRROR = np.diag([1.0, -1.0, 1.0])
"""Left-right mirror of an image (``I[:, ::-1]``) in direction space: (x, y, z) -> (x, -y, z).

An up vector v of I becomes ``MIRROR @ v`` in the mirrored image (a reflection, not a rotation).
"""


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
    broadcast multiply-add. Angles use float32 arctan2 (SIMD); the latitude is
    atan2(z, sqrt(x^2 + y^2)), which stays accurate at the poles.
    """
    in_h, in_w = in_hw
    lam = longitudes(out_w)
    cos_lam, sin_lam = np.cos(lam), np.sin(lam)
    cos_phi = np.cos(phi_rows).astype(np.float32)[:, None]
    sin_phi = np.sin(phi_rows).astype(np.float32)[:, None]
    shape = (len(phi_rows), out_w)
    x, y, z = (np.empty(shape, np.float32) for _ in range(3))
    for k, comp in enumerate((x, y, z)):
        column_term = (q[k, 0] * cos_lam - q[k, 1] * sin_lam).astype(np.float32)[None, :]
        np.multiply(cos_phi, column_term, out=comp)
        comp += np.float32(q[k, 2]) * sin_phi
    map_u = np.arctan2(y, x)  # minus the source longitude
    map_u *= np.float32(-in_w / (2.0 * np.pi))
    map_u += np.float32(in_w / 2.0 - 0.5 + pad)
    np.multiply(x, x, out=x)
    np.multiply(y, y, out=y)
    x += y
    np.sqrt(x, out=x)
    map_v = np.arctan2(z, x)  # the source latitude
    map_v *= np.float32(-in_h / np.pi)
    map_v += np.float32(in_h / 2.0 - 0.5 + pad)
    return map_u, map_v


def _row_blocks(out_hw: tuple[int, int]) -> list[slice]:
    """Output row blocks for the thread pool, sized so that their temporaries stay in cache."""
    out_h, out_w = out_hw
    count = min(out_h, max(_map_threads, out_h * out_w // _MAP_CHUNK_PIXELS))
    bounds = np.linspace(0, out_h, count + 1).astype(int)
    return [slice(a, b) for a, b in itertools.pairwise(bounds) if b > a]


def sampling_map(
    rotation: np.ndarray,
    in_hw: tuple[int, int],
    out_hw: tuple[int, int],
    pad: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Source (column, row) of every output pixel of out(d) = I(R^T d), float32 (H_out, W_out).

    Coordinates are in pixels of the source padded by ``pad`` (see ``pad_for_sampling``).
    Blocks of rows are computed on a thread pool (NumPy releases the GIL).
    """
    q = _check_rotation(rotation).T
    phi = latitudes(out_hw[0])
    blocks = _row_blocks(out_hw)
    parts = list(_map_pool.map(lambda rows: _map_rows(q, phi[rows], in_hw, out_hw[1], pad), blocks))
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _remap(padded: np.ndarray, maps: tuple[np.ndarray, np.ndarray | None], flag: int) -> np.ndarray:
    out = cv2.remap(padded, maps[0], maps[1], flag, borderMode=cv2.BORDER_REPLICATE)
    if padded.ndim == 3 and out.ndim == 2:
        out = out[:, :, None]
    return out


def _interpolation_flag(interpolation: str) -> int:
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
) -> np.ndarray:
    """Fill ``out`` block of rows by block of rows on the thread pool: ``sample(maps)`` gets
    the block's float32 source (column, row) maps while they are still in cache, so the
    full-size map is never materialised."""
    q = rotation.T
    out_hw = out.shape[:2]
    phi = latitudes(out_hw[0])

    def fill(rows: slice) -> None:
        out[rows] = sample(_map_rows(q, phi[rows], in_hw, out_hw[1], pad))

    list(_map_pool.map(fill, _row_blocks(out_hw)))
    return out


def _rotate_blocks(
    padded: np.ndarray,
    rotation: np.ndarray,
    in_hw: tuple[int, int],
    out_hw: tuple[int, int],
    pad: int,
    flag: int,
) -> np.ndarray:
    """Map and remap ``padded`` block by block (``_sample_blocks``)."""
    # cv2 quantises float maps to 1/32 pixel for integer images anyway; doing it per block
    # is faster. Float images keep float maps, which cv2 interpolates exactly.
    fixed_point = padded.dtype != np.float32 and max(padded.shape[:2]) < _INT16_LIMIT

    def sample(maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        if fixed_point:
            maps = cv2.convertMaps(*maps, cv2.CV_16SC2, nninterpolation=flag == cv2.INTER_NEAREST)
        return _remap(padded, maps, flag)

    out = np.empty((*out_hw, *padded.shape[2:]), padded.dtype)
    return _sample_blocks(rotation, in_hw, out, pad, sample)


def rotate(
    image: np.ndarray,
    rotation: np.ndarray,
    out_hw: tuple[int, int] | None = None,
    interpolation: Interpolation = "bilinear",
) -> np.ndarray:
    """Rotate an equirectangular image: out(d) = image(R^T d) for every output direction d.

    ``image``: (H, 2H) or (H, 2H, 1..4), uint8/uint16/float32; the result has the same dtype
    and channels, size ``out_hw`` = (H_out, W_out) (default: the input's). Longitude wraps and
    samples across a pole continue on the opposite meridian. A rotation about z by a multiple
    of 2*pi/W with an unchanged size is an exact column shift. Bicubic and Lanczos results of
    float images are clipped to the input's range (the kernels overshoot).
    """
    check_equirect(image)
    rotation = _check_rotation(rotation)
    flag = _interpolation_flag(interpolation)
    out_h, out_w = _out_shape(image, out_hw)
    if (out_h, out_w) == image.shape[:2]:
        shift = yaw_shift_columns(rotation, image.shape[1])
        if shift is not None:
            return np.roll(image, shift, axis=1)
    pad = _KERNEL_REACH[interpolation]
    out = _rotate_blocks(
        pad_for_sampling(image, pad),
        rotation,
        image.shape[:2],
        (out_h, out_w),
        pad,
        flag,
    )
    if image.dtype == np.float32 and interpolation in ("bicubic", "lanczos"):
        np.clip(out, image.min(), image.max(), out=out)
    return out


def rotate_depth(
    depth: np.ndarray,
    rotation: np.ndarray,
    out_hw: tuple[int, int] | None = None,
    max_relative_step: float = 0.05,
) -> np.ndarray:
    """Depth-safe rotation of a depth map (H, 2H) float32, metres along the ray, 0 = invalid.

    Each output pixel is bilinear where its four source neighbours are all valid and lie on one
    surface (max/min <= 1 + ``max_relative_step``), and the nearest source value otherwise. So
    no value is ever interpolated across a depth edge (no flying pixels), invalid pixels never
    bleed into valid ones, and a yaw by whole columns is an exact shift. Depth values are moved
    between pixels, never changed by the rotation itself.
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
    rotation = _check_rotation(rotation)
    out_h, out_w = _out_shape(depth, out_hw)
    if (out_h, out_w) == depth.shape:
        shift = yaw_shift_columns(rotation, depth.shape[1])
        if shift is not None:
            return np.roll(depth, shift, axis=1)
    padded = pad_for_sampling(depth, 1)
    block = np.ones((2, 2), np.uint8)
    # min / max over the 2x2 block whose top-left pixel is the sample's floor, one image.
    block_min = cv2.erode(padded, block, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
    block_max = cv2.dilate(padded, block, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
    bounds = np.dstack([block_min, block_max])
    step = np.float32(1.0 + max_relative_step)

    def sample(maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        corner_maps = (maps[0] - np.float32(0.5), maps[1] - np.float32(0.5))
        low, high = cv2.split(_remap(bounds, corner_maps, cv2.INTER_NEAREST))
        smooth = (low > 0) & (high <= low * step)
        linear = _remap(padded, maps, cv2.INTER_LINEAR)
        return np.where(smooth, linear, _remap(padded, maps, cv2.INTER_NEAREST))

    return _sample_blocks(rotation, depth.shape, np.empty((out_h, out_w), np.float32), 1, sample)


# --------------------------------------------------------------------------------------------
# Pinhole (perspective) views
# --------------------------------------------------------------------------------------------


def perspective_focal(width: int, fov_deg: float) -> float:
    """Focal length in pixels of a pinhole view ``width`` pixels wide with horizontal FOV
    ``fov_deg`` degrees: f = (W / 2) / tan(fov / 2)."""
    if not 0.0 < fov_deg < 180.0:
        raise ValueError(f"fov_deg must be in (0, 180). Got {fov_deg}.")
    return 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)


def perspective_pixel_to_direction(
    u: np.ndarray | float,
    r: np.ndarray | float,
    rotation: np.ndarray,
    fov_deg: float,
    width: int,
    height: int,
) -> np.ndarray:
    """Unit directions (..., 3), in the panorama's frame, of pixels (``u``, ``r``) of a view.

    The view is a pinhole camera at the sphere's centre whose frame is the panorama's frame
    turned by ``rotation``: it looks along ``rotation @ (1, 0, 0)``, its image right is
    ``rotation @ (0, -1, 0)`` and its image up ``rotation @ (0, 0, 1)`` (so ``rotation = I``
    looks at the panorama's centre, upright). Pixel centres sit at integers (OpenCV's
    convention, as ``cv2.remap`` and the line segment detector use them), the principal point
    at ((W - 1) / 2, (H - 1) / 2), square pixels of focal ``perspective_focal(W, fov_deg)``::

        ray = (f, -(u - cx), -(r - cy)),   d = rotation @ ray / |ray|
    """
    rot = _check_rotation(rotation)
    f = perspective_focal(width, fov_deg)
    u = np.asarray(u, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    u, r = np.broadcast_arrays(u, r)
    ray = np.stack([np.full(u.shape, f), (width - 1) / 2.0 - u, (height - 1) / 2.0 - r], -1)
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    return ray @ rot.T


def perspective_map(
    rotation: np.ndarray,
    fov_deg: float,
    out_hw: tuple[int, int],
    in_hw: tuple[int, int],
    pad: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Source (column, row), float32 (H_out, W_out) each, of every pixel of a pinhole view
    (see ``perspective_pixel_to_direction``) in an ``in_hw`` panorama padded by ``pad`` pixels
    (see ``pad_for_sampling``), ready for ``cv2.remap``."""
    out_h, out_w = int(out_hw[0]), int(out_hw[1])
    if out_h < 1 or out_w < 1:
        raise ValueError(f"out_hw must be positive. Got {out_hw}.")
    rows, cols = np.mgrid[0:out_h, 0:out_w]
    d = perspective_pixel_to_direction(cols, rows, rotation, fov_deg, out_w, out_h)
    u, r = lonlat_to_pixel(*direction_to_lonlat(d), in_hw[1], in_hw[0])
    return (u + pad).astype(np.float32), (r + pad).astype(np.float32)


def perspective_view(
    image: np.ndarray,
    rotation: np.ndarray,
    fov_deg: float,
    out_hw: tuple[int, int],
    interpolation: Interpolation = "bilinear",
) -> np.ndarray:
    """A pinhole view (H_out, W_out[, C]) of an equirectangular ``image``, same dtype.

    out(u, r) = image(d(u, r)) with d from ``perspective_pixel_to_direction``; samples wrap
    across the seam and the poles like ``rotate``.
    """
    check_equirect(image)
    flag = _interpolation_flag(interpolation)
    pad = _KERNEL_REACH[interpolation]
    maps = perspective_map(rotation, fov_deg, out_hw, image.shape[:2], pad)
    return _remap(pad_for_sampling(image, pad), maps, flag)
