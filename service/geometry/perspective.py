"""Pinhole (perspective) views of an equirectangular panorama, through the resampling core."""

from __future__ import annotations

import functools
import math

import numpy as np

from service.geometry.resample import (
    KERNEL_REACH,
    Interpolation,
    check_equirect,
    direction_pixels,
    interpolation_flag,
    pad_for_sampling,
    remap,
)
from service.geometry.sphere import check_rotation, direction_to_lonlat, lonlat_to_pixel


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
    rot = check_rotation(rotation)
    f = perspective_focal(width, fov_deg)
    u = np.asarray(u, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    u, r = np.broadcast_arrays(u, r)
    ray = np.stack([np.full(u.shape, f), (width - 1) / 2.0 - u, (height - 1) / 2.0 - r], -1)
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    return ray @ rot.T


@functools.lru_cache(maxsize=16)
def camera_rays(fov_deg: float, out_hw: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) float32 unit rays of a view's pixels in its own frame (``rotation = I`` of
    ``perspective_pixel_to_direction``), computed once per field of view and size, read-only."""
    out_h, out_w = int(out_hw[0]), int(out_hw[1])
    if out_h < 1 or out_w < 1:
        raise ValueError(f"out_hw must be positive. Got {out_hw}.")
    rows, cols = np.mgrid[0:out_h, 0:out_w]
    rays = perspective_pixel_to_direction(cols, rows, np.eye(3), fov_deg, out_w, out_h)
    rays = rays.astype(np.float32)
    rays.flags.writeable = False
    return rays


def perspective_map(
    rotation: np.ndarray,
    fov_deg: float,
    out_hw: tuple[int, int],
    in_hw: tuple[int, int],
    pad: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Source (column, row), float32 (H_out, W_out) each, of every pixel of a pinhole view
    (see ``perspective_pixel_to_direction``) in an ``in_hw`` panorama padded by ``pad`` pixels
    (see ``pad_for_sampling``), ready for ``cv2.remap``; in float64 (for maps made once and
    cached, as the line detection's; ``fast_perspective_map`` for a view's own)."""
    out_h, out_w = int(out_hw[0]), int(out_hw[1])
    if out_h < 1 or out_w < 1:
        raise ValueError(f"out_hw must be positive. Got {out_hw}.")
    rows, cols = np.mgrid[0:out_h, 0:out_w]
    d = perspective_pixel_to_direction(cols, rows, rotation, fov_deg, out_w, out_h)
    u, r = lonlat_to_pixel(*direction_to_lonlat(d), in_hw[1], in_hw[0])
    return (u + pad).astype(np.float32), (r + pad).astype(np.float32)


def fast_perspective_map(
    rotation: np.ndarray,
    fov_deg: float,
    out_hw: tuple[int, int],
    in_hw: tuple[int, int],
    pad: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """``perspective_map`` in float32, for views cut once each: the ``camera_rays`` turned by
    ``rotation``, their pixels as the rotation core finds them (``direction_pixels``, within
    0.01 degrees)."""
    rays = camera_rays(float(fov_deg), (int(out_hw[0]), int(out_hw[1])))
    d = rays.reshape(-1, 3) @ check_rotation(rotation).T.astype(np.float32)
    components = (
        np.ascontiguousarray(c).reshape(rays.shape[:2]) for c in (-d[:, 0], d[:, 1], d[:, 2])
    )
    return direction_pixels(*components, in_hw, pad)


def perspective_views(
    image: np.ndarray,
    rotations: np.ndarray,
    fov_deg: float,
    out_hw: tuple[int, int],
    interpolation: Interpolation = "bilinear",
) -> np.ndarray:
    """Pinhole views (N, H_out, W_out[, C]) of an equirectangular ``image`` for (N, 3, 3)
    ``rotations``, same dtype; the image is padded once for all of them, each view's map made
    by ``fast_perspective_map``.

    out(u, r) = image(d(u, r)) with d from ``perspective_pixel_to_direction``; samples wrap
    across the seam and the poles like ``rotate``.
    """
    check_equirect(image)
    flag = interpolation_flag(interpolation)
    pad = KERNEL_REACH[interpolation]
    padded = pad_for_sampling(image, pad)
    return np.stack(
        [
            remap(
                padded, fast_perspective_map(rotation, fov_deg, out_hw, image.shape[:2], pad), flag
            )
            for rotation in rotations
        ]
    )
