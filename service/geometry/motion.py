"""Motion on the sphere: the rotation between two frames of a 360 video, found from tracked
features (a visual gyroscope), directions and rotations interpolated along geodesics, and the
robust weighted mean of unit vectors.

The rotation between frames: features of a small grey equirectangular frame (corners away
from the poles, where the projection stretches) are tracked into the next one by pyramidal
Lucas-Kanade, forwards and back (a track that does not come back to its start is dropped);
the frame is padded with its own columns across the seam so that tracks cross it. Each pair
of pixels becomes a pair of directions (``sphere``'s pixel convention), and the rotation
``R`` with ``d_next = R d_prev`` for the scene's static points is found by RANSAC over pairs
of tracks, then least squares (Kabsch) on the inliers: moving objects and near points seen
with parallax are left out.

The robust mean (``robust_mean``) minimises sum w_i rho(theta_i), theta_i the geodesic angle
to each vector and rho Cauchy's log(1 + (theta/s)^2), by iteratively reweighted means from
the weighted medoid: a vector off by tens of degrees, or flipped, weighs almost nothing, as
long as it is not most of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from service.geometry import sphere


def kabsch(a: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The rotation R minimising sum w |b_i - R a_i|^2 for unit vectors ``a``, ``b`` (n, 3);
    also for a stack (k, n, 3) of such sets at once, giving (k, 3, 3)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    w = np.ones(a.shape[:-1]) if weights is None else np.asarray(weights, float)
    m = np.einsum("...ni,...nj->...ij", b * w[..., None], a)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0, 1.0, d)
    fix = np.ones((*d.shape, 3))
    fix[..., 2] = d
    return (u * fix[..., None, :]) @ vt


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """The angle of a rotation matrix, degrees, in [0, 180]."""
    r = np.asarray(rotation, float)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return math.degrees(math.atan2(float(np.linalg.norm(axis)), float(np.trace(r)) - 1.0))


def rotation_log(rotation: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle in radians) of a rotation matrix."""
    r = np.asarray(rotation, float)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    sin2 = float(np.linalg.norm(axis))
    angle = math.atan2(sin2, float(np.trace(r)) - 1.0)
    if sin2 > 1e-9:
        return axis / sin2 * angle
    if angle < 1.0:  # near the identity: the axis vector is 2 sin(angle) times the axis
        return axis / 2.0
    # near a half turn: the axis is the column of R + I of largest norm
    plus = r + np.eye(3)
    column = plus[:, int(np.argmax(np.linalg.norm(plus, axis=0)))]
    return column / np.linalg.norm(column) * angle


def rotation_exp(vector: np.ndarray) -> np.ndarray:
    """The rotation of a rotation vector (axis times angle in radians): ``rotation_log``'s
    inverse."""
    angle = float(np.linalg.norm(vector))
    return np.eye(3) if angle < 1e-12 else sphere.axis_angle_matrix(vector, angle)


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Unit vectors a share ``t`` of the way from unit ``a`` to unit ``b`` along their great
    circle, shape (..., 3) for ``t`` of shape (...). Antipodal ends have no one great circle:
    the path then turns about any axis perpendicular to ``a``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.asarray(t, float)[..., None]
    angle = math.atan2(float(np.linalg.norm(np.cross(a, b))), float(a @ b))
    if angle < 1e-9:
        return np.broadcast_to(a, (*t.shape[:-1], 3)).copy()
    if math.pi - angle < 1e-9:
        helper = np.eye(3)[int(np.argmin(np.abs(a)))]
        b = np.cross(np.cross(a, helper), a)
        b /= np.linalg.norm(b)  # a quarter turn away, then twice as far
        return np.cos(t * angle) * a + np.sin(t * angle) * b
    out = (np.sin((1.0 - t) * angle) * a + np.sin(t * angle) * b) / math.sin(angle)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def angles_deg(vectors: np.ndarray, to: np.ndarray) -> np.ndarray:
    """Geodesic angles, degrees, between unit ``vectors`` (n, 3) and one unit vector ``to``."""
    return np.atleast_1d(sphere.angular_error_deg(vectors, np.broadcast_to(to, vectors.shape)))


def cauchy(angles_deg: np.ndarray, scale_deg: float) -> np.ndarray:
    """Cauchy's loss log(1 + (theta / s)^2) of angles in degrees."""
    return np.log1p((np.asarray(angles_deg) / scale_deg) ** 2)


def robust_mean(
    vectors: np.ndarray,
    weights: np.ndarray,
    scale_deg: float,
    iterations: int = 20,
    start: np.ndarray | None = None,
) -> tuple[np.ndarray | None, np.ndarray]:
    """The unit vector that minimises sum w_i rho(theta_i) over unit ``vectors`` (n, 3) with
    ``weights`` (n,) >= 0 (module docstring), found from ``start`` (None: the weighted
    medoid), and each vector's final weight w_i / (1 + (theta_i / s)^2); (None, zeros) where
    every weight is 0."""
    vectors = np.asarray(vectors, float).reshape(-1, 3)
    weights = np.asarray(weights, float).reshape(-1)
    if not len(vectors) or weights.sum() <= 0:
        return None, np.zeros(len(vectors))
    if start is None:
        pairwise = sphere.angular_error_deg(vectors[:, None, :], vectors[None, :, :])
        costs = (cauchy(np.atleast_2d(pairwise), scale_deg) * weights[None, :]).sum(axis=1)
        costs[weights <= 0] = np.inf
        start = vectors[int(np.argmin(costs))]
    mean = np.asarray(start, float)
    final = weights
    for _ in range(iterations):
        final = weights / (1.0 + (angles_deg(vectors, mean) / scale_deg) ** 2)
        total = (final[:, None] * vectors).sum(axis=0)
        norm = float(np.linalg.norm(total))
        if norm < 1e-12:
            break
        moved = total / norm
        done = float(sphere.angular_error_deg(moved, mean)) < 1e-7
        mean = moved
        if done:
            break
    return mean, final


@dataclass(frozen=True)
class TrackerSettings:
    """How frames are tracked: ``height`` of the grey frames (the width is twice that),
    ``max_features`` corners within ``max_latitude_deg`` of the equator, at least
    ``min_distance`` pixels apart; Lucas-Kanade's ``window`` and pyramid ``levels``; a track
    must come back within ``back_px`` pixels; RANSAC's ``iterations``, inlier threshold
    ``inlier_px`` (in pixels of the grey frame) and the link's acceptance: at least
    ``min_inliers`` inliers making ``min_share`` of the tracks."""

    height: int = 256
    max_features: int = 400
    max_latitude_deg: float = 62.0
    min_distance: int = 7
    quality: float = 0.01
    window: int = 21
    levels: int = 3
    back_px: float = 0.5
    iterations: int = 96
    inlier_px: float = 1.0
    min_inliers: int = 24
    min_share: float = 0.35


@dataclass(frozen=True)
class FrameLink:
    """The rotation between two frames: ``rotation`` R, with d_next = R d_prev for the
    scene's static directions, and its support (``inliers`` of ``tracks``)."""

    rotation: np.ndarray
    inliers: int
    tracks: int


class FrameTracker:
    """Rotations between grey equirectangular frames of ``settings.height`` rows
    (``TrackerSettings``); ``features`` of a frame are found once and tracked into any later
    one (``link``). RANSAC draws from a generator seeded once, so a run is repeatable."""

    def __init__(self, settings: TrackerSettings | None = None, seed: int = 0) -> None:
        self.settings = settings or TrackerSettings()
        height = self.settings.height
        self.shape = (height, 2 * height)
        self.pad = self.settings.window + 8
        band = round(height * (90.0 - self.settings.max_latitude_deg) / 180.0)
        mask = np.zeros((height, 2 * height + 2 * self.pad), np.uint8)
        mask[band : height - band, self.pad : self.pad + 2 * height] = 255
        self._mask = mask
        self._rng = np.random.default_rng(seed)
        self._criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03)

    def padded(self, grey: np.ndarray) -> np.ndarray:
        """A grey frame (``shape``) with ``pad`` of its own columns added across the seam."""
        if grey.shape != self.shape or grey.dtype != np.uint8:
            raise ValueError(f"frames must be {self.shape} uint8. Got {grey.shape} {grey.dtype}.")
        return cv2.copyMakeBorder(grey, 0, 0, self.pad, self.pad, cv2.BORDER_WRAP)

    def features(self, padded: np.ndarray) -> np.ndarray:
        """Corners of a padded frame to track, (n, 1, 2) float32 (possibly n = 0)."""
        found = cv2.goodFeaturesToTrack(
            padded,
            self.settings.max_features,
            self.settings.quality,
            self.settings.min_distance,
            mask=self._mask,
        )
        return np.empty((0, 1, 2), np.float32) if found is None else found

    def directions(self, points: np.ndarray) -> np.ndarray:
        """Unit directions (n, 3) of points (n, 2) in padded-frame pixels."""
        height, width = self.shape
        lam, phi = sphere.pixel_to_lonlat(points[:, 0] - self.pad, points[:, 1], width, height)
        return sphere.lonlat_to_direction(lam, phi)

    def link(self, before: np.ndarray, points: np.ndarray, after: np.ndarray) -> FrameLink | None:
        """The rotation from the padded frame ``before``, whose ``features`` are ``points``,
        to the padded frame ``after``; None where too few tracks agree (a cut, a frame
        replaced, no texture)."""
        s = self.settings
        if len(points) < s.min_inliers:
            return None
        lk = {"winSize": (s.window, s.window), "maxLevel": s.levels, "criteria": self._criteria}
        ahead, found, _ = cv2.calcOpticalFlowPyrLK(before, after, points, None, **lk)
        back, found_back, _ = cv2.calcOpticalFlowPyrLK(after, before, ahead, None, **lk)
        distance = np.linalg.norm((back - points)[:, 0], axis=1)
        kept = (found[:, 0] == 1) & (found_back[:, 0] == 1) & (distance < s.back_px)
        if kept.sum() < s.min_inliers:
            return None
        a = self.directions(points[kept, 0])
        b = self.directions(ahead[kept, 0])
        rotation, inliers = self._ransac(a, b)
        if inliers.sum() < max(s.min_inliers, s.min_share * len(a)):
            return None
        return FrameLink(rotation, int(inliers.sum()), len(a))

    def _ransac(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.settings
        threshold = s.inlier_px * 2.0 * math.pi / self.shape[1]  # radians per pixel
        pairs = self._rng.integers(0, len(a), (s.iterations, 2))
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        candidates = kabsch(a[pairs], b[pairs])  # (k, 3, 3)
        residual = np.linalg.norm(b[None] - np.einsum("kij,nj->kni", candidates, a), axis=2)
        counts = (residual < threshold).sum(axis=1)
        inliers = residual[int(np.argmax(counts))] < threshold
        for _ in range(2):  # least squares on the inliers, then their set again
            rotation = kabsch(a[inliers], b[inliers])
            inliers = np.linalg.norm(b - a @ rotation.T, axis=1) < threshold
        return rotation, inliers
