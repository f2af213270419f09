"""Sphere conventions: pixels, directions, up vectors, rotations and angles.

This module is the only place where the conventions of ``docs/conventions.md`` are written
down; every other module imports them from here.

Frame and pixels (H rows, W = 2H columns, pixel centres at half-integers)::

    column u -> longitude lam = 2*pi*(u + 0.5)/W - pi      (-pi .. pi, left to right)
    row    r -> latitude  phi = pi/2 - pi*(r + 0.5)/H      (+pi/2 top .. -pi/2 bottom)
    d(lam, phi) = (cos(phi)*cos(lam), -cos(phi)*sin(lam), sin(phi))

x looks at the image centre, y to the viewer's left, z up. The upright vector ``v`` of an image
is the unit direction, in its frame, that points to the world's up. ``Q(v)`` is the rotation of
smallest angle with ``Q(v) @ v = (0, 0, 1)``; aligning is ``aligned(d) = I(Q(v)^T d)``, which is
``resample.rotate(I, Q(v))``. Angles are in degrees at the public interface unless a name says
radians.
"""

from __future__ import annotations

import math

import numpy as np

UP = np.array([0.0, 0.0, 1.0])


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


def tilt_matrix(azimuth_rad: float, angle_rad: float) -> np.ndarray:
    """Rotation by ``angle_rad`` about the horizontal axis at azimuth ``azimuth_rad`` (from +x
    towards +y): a tilt of the up vector by that angle."""
    axis = np.array([math.cos(azimuth_rad), math.sin(azimuth_rad), 0.0])
    return axis_angle_matrix(axis, angle_rad)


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


def photo_sphere_pose_to_vector(pitch_deg: float, roll_deg: float) -> np.ndarray:
    """The up vector of a camera whose Photo Sphere pose (``GPano:PosePitchDegrees``,
    ``PoseRollDegrees``: aircraft angles, pitch raising the image centre above the horizon,
    roll turning the horizon counterclockwise in the image) is given, in degrees:
    (sin p, sin r cos p, cos r cos p), so the pose's roll is minus this frame's."""
    return pitch_roll_to_vector(pitch_deg, -roll_deg)


def vector_to_photo_sphere_pose(
    v: np.ndarray | list[float] | tuple[float, ...],
) -> tuple[float, float]:
    """(pitch, roll) of the Photo Sphere pose with up vector ``v``, degrees: pitch in
    [-90, 90], roll in (-180, 180]."""
    pitch, roll = vector_to_pitch_roll(v)
    return pitch, 180.0 if roll == 180.0 else (-roll + 0.0)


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


_EYE = np.eye(3)
_ORTHONORMAL_TOLERANCE = 1e-6 + 1e-5 * _EYE  # np.allclose's atol + rtol * |I|


def check_rotation(rotation: np.ndarray) -> np.ndarray:
    """``rotation`` as a float64 3x3 array; ``ValueError`` unless it is a proper rotation."""
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise ValueError(f"rotation must be a finite 3x3 matrix. Got shape {r.shape}.")
    # np.allclose(r @ r.T, I, atol=1e-6) and det(r) >= 0, without their per-call overhead
    orthonormal = np.all(np.abs(r @ r.T - _EYE) <= _ORTHONORMAL_TOLERANCE)
    (a, b, c), (d, e, f), (g, h, i) = r.tolist()
    if not orthonormal or a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0:
        raise ValueError("rotation must be a proper rotation matrix (orthonormal, det +1).")
    return r


def column_shift_rotation(shift: int, width: int) -> np.ndarray:
    """The rotation R with ``rotate(I, R) == np.roll(I, shift, axis=1)`` for W = ``width``.

    An up vector v of I becomes ``R @ v`` in the shifted image.
    """
    return yaw_matrix(-2.0 * math.pi * shift / width)


MIRROR = np.diag([1.0, -1.0, 1.0])
"""Left-right mirror of an image (``I[:, ::-1]``) in direction space: (x, y, z) -> (x, -y, z).

An up vector v of I becomes ``MIRROR @ v`` in the mirrored image (a reflection, not a rotation).
"""
