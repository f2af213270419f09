"""Geometric refinement of a learned up vector with the vertical vanishing point.

The CNN's up vector ``v0`` is robust (it has the right sign) but coarse, a few to tens of
degrees off. In man-made scenes the vertical edges are great circles through the true up
vector, so the line segments of the panorama pin it down to a fraction of a degree:

1. ``detect_segments``: the panorama (``line_image``: grey, shrunk to at most ``MAX_HEIGHT``
   rows so that the cost does not grow with the input; an underexposed one's levels stretched
   and lightly smoothed, so that dark captures give segments too) is sampled into pinhole
   views by the rotation core
   (``perspective.perspective_map``); OpenCV's line segment detector finds segments in each, and
   each segment's endpoints become unit directions d1, d2 in the panorama's frame. A segment
   is its great circle's unit normal n = (d1 x d2) / |d1 x d2|, weighted by its angular length.
2. ``refine_upright``: a vertical segment has n . v = 0. Segments with |n . v0| < sin(gate)
   (gate = ``max_deviation_deg``) are the only ones a vertical within the gate can explain.
   Intersections n_i x n_j of pairs of the longest ones are candidate vanishing points; the
   one within the gate of v0 with the largest robust support wins (in a Manhattan room the
   horizontal vanishing points lie >= 60 degrees from a v0 that is <= 30 degrees off, so this
   is the vertical family). It is polished by iteratively reweighted least squares,
   min sum w (n . v)^2 over unit v (the smallest eigenvector of sum w n n^T) with Cauchy
   weights and a shrinking residual gate. The next two best-supported candidates (at least
   3 degrees away) are polished too, and one of them replaces it only if its frame explains
   1.25 times the segment length (its vertical inliers plus the Manhattan support of its
   horizontal axes): a bundle of near-vertical lines that meet a few degrees off (curtain
   folds) can outnumber a room's vertical edges, but not its whole frame.
3. The result is accepted only with enough inliers (count and total length) whose directions
   cover enough azimuth sectors around v on enough distinct great circles (one long floor
   seam split into many segments counts once), holding a large enough share of the long
   segments near v0 (accidental intersections of unrelated segments do not) or, failing that
   share, with strong Manhattan evidence (``manhattan_axes``: many segments through the two
   horizontal vanishing points of a frame with that vertical, as in a room whose long floor
   and ceiling edges outnumber its vertical ones) or with converging lines (at least
   ``MIN_CONVERGING_LINES`` distinct great circles through it, all around: tree trunks and
   poles, which lean a little each, so that few of them fall within the 1-degree inlier
   tolerance and the share stays low, while their common point is still well defined), and
   within the gate of v0; otherwise v0 is returned. The sign always follows v0.

Contract: ``refine_upright(...).vector`` is v0 (normalised) when ``refined`` is False, and
otherwise within ``max_deviation_deg`` of v0. A v0 that is far off can be "refined" onto a
different line family (e.g. a horizontal vanishing point) only if that family lies within the
gate of v0; refinement sharpens a prior, it does not replace it. The gates were
compared on training data (docs/results.md); the default stays at 30 degrees. The service calls this
through ``service.pipeline.refine_estimate``, which searches a wider gate when this one finds
nothing, shows every answer to the CNN, and lets the CNN choose among the axes of the room
frame (``room_axes``) when it is far off or upside down.

Frame and units: the rotation core's (``docs/conventions.md``); vectors
are unit 3-vectors in the input panorama's frame, angles are degrees unless a name says
radians.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import cv2
import numpy as np

from service.geometry import perspective, resample, sphere
from service.io import pixels

MAX_HEIGHT = 512  # panoramas are shrunk to at most 1024 x 512 before the views are sampled
VIEW_SIZE = 216  # pixels, width = height of each view (1.9 pixels per degree at its centre)
VIEW_FOV_DEG = 90.0
STRETCH_PERCENTILES = (0.5, 99.5)  # an underexposed image's levels mapped to 0 and 255 ...
UNDEREXPOSED_LEVEL = 128.0  # ... when its upper one is below this (under half the range)
SMOOTHING_SIGMA_PX = 1.0  # Gaussian smoothing of a stretched line image (its raised noise)
MIN_SEGMENT_PX = 12.0  # shortest segment kept, in view pixels (about 6 degrees at the centre)
BORDER_PX = 2.0  # segments along a view's border (both ends this close to it) are dropped
LINE_BIN_DEG = 5.0  # great circles through v closer than this in azimuth count as one line
MIN_MANHATTAN_DEG = 500.0  # segment length (degrees) meeting at a room frame's horizon axes
MIN_CONVERGING_LINES = 20  # distinct great circles through a vertical that needs no share ...
CONVERGING_SECTORS = 7  # ... when they cover this many of the 8 azimuth sectors around it

_CANDIDATE_SEGMENTS = 48  # the longest gated segments whose pairwise intersections are tried
_RIVAL_CANDIDATES = 3  # the best-supported candidates that are polished and compared
_RIVAL_SEPARATION_DEG = 3.0  # ... at least this far apart, before and after polishing
_RIVAL_SEPARATION_COS = math.cos(math.radians(_RIVAL_SEPARATION_DEG))
_RIVAL_MARGIN = 1.25  # a rival replaces the best-supported one if its frame explains this much more
_SCORE_TOLERANCE_DEG = 1.5
_INLIER_DEG = 1.0
LONG_SEGMENT_DEG = 12.0  # segments at least this long (angle) count in the support share


@dataclass(frozen=True)
class LineSegments:
    """Line segments of a panorama as great circles, in the panorama's frame.

    ``normals``: (N, 3) unit normals of the segments' great circles (sign arbitrary);
    ``lengths``: (N,) angular lengths in radians; ``midpoints``: (N, 3) unit directions of the
    segments' middles.
    """

    normals: np.ndarray
    lengths: np.ndarray
    midpoints: np.ndarray

    @classmethod
    def from_endpoints(cls, d1: np.ndarray, d2: np.ndarray) -> LineSegments:
        """The segments from unit direction ``d1[k]`` to ``d2[k]`` (N, 3 each; N may be 0)."""
        cross = np.cross(d1, d2).reshape(-1, 3)
        sin_len = np.linalg.norm(cross, axis=1)
        mid = (d1 + d2).reshape(-1, 3)
        return cls(
            cross / sin_len[:, None],
            np.arctan2(sin_len, np.sum(d1 * d2, axis=-1).reshape(-1)),
            mid / np.linalg.norm(mid, axis=1, keepdims=True),
        )

    @classmethod
    def concatenate(cls, parts: Sequence[LineSegments]) -> LineSegments:
        """The segments of ``parts``, in their order."""
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)))

    def __len__(self) -> int:
        return len(self.lengths)


VALID_MARGIN_DEG = 2.0  # segments this close to a partial panorama's uncaptured part are dropped


def segments_within(segments: LineSegments, valid: np.ndarray) -> LineSegments:
    """The ``segments`` whose middles lie in a partial panorama's captured part (``valid``,
    H x 2H bool) at least ``VALID_MARGIN_DEG`` from its edge: the edge of the capture is a
    line of the canvas, not of the scene."""
    height = valid.shape[0]
    margin = max(1, round(VALID_MARGIN_DEG * height / 180.0))
    kernel = np.ones((2 * margin + 1, 2 * margin + 1), np.uint8)
    inner = cv2.erode(valid.astype(np.uint8), kernel) > 0
    lam, phi = sphere.direction_to_lonlat(segments.midpoints)
    u, r = sphere.lonlat_to_pixel(lam, phi, valid.shape[1], height)
    columns = np.rint(u).astype(int) % valid.shape[1]
    rows = np.clip(np.rint(r).astype(int), 0, height - 1)
    keep = inner[rows, columns]
    return LineSegments(*(getattr(segments, f.name)[keep] for f in fields(LineSegments)))


@dataclass(frozen=True)
class Refinement:
    """The outcome of ``refine_upright``.

    ``vector``: unit up vector in the input's frame, the refined one when ``refined`` and v0
    (normalised) otherwise. ``inliers``: segments within ``_INLIER_DEG`` of the vertical
    found (0 if none was found); ``azimuth_coverage``: how many of the 8 azimuth sectors (45
    degrees each, around the vertical) hold inliers; ``residual_deg``: their length-weighted
    RMS angle to the vertical vanishing point (NaN if none); ``reason``: "refined" or why v0
    was kept; ``confidence`` in [0, 1]: the strength of the line evidence (inlier length,
    coverage, residual), reported for a rejected candidate too; ``correction_deg``: the angle
    between the candidate and v0 (NaN if none was found); ``support_share``: the share of the
    long gated segments (>= ``LONG_SEGMENT_DEG``, within the gate of v0) that are inliers;
    ``lines``: the distinct great circles among the inliers (occupied ``LINE_BIN_DEG`` bins of
    their azimuth about the vertical, modulo 180 degrees), so that one long line split into
    many segments (a floor-tile seam through the nadir, say) counts once;
    ``manhattan_deg``: the Manhattan support of the candidate (``manhattan_axes``; 0 if none);
    ``weak``: found by the relaxed search of a line-free answer, or by its horizon lines
    (``pipeline.upright.sharpen_line_free``), which sharpen that answer but weigh it as one.
    """

    vector: np.ndarray
    refined: bool
    inliers: int
    azimuth_coverage: int
    residual_deg: float
    reason: str
    confidence: float
    correction_deg: float = math.nan
    support_share: float = 0.0
    lines: int = 0
    manhattan_deg: float = 0.0
    weak: bool = False


# --------------------------------------------------------------------------------------------
# Line segments
# --------------------------------------------------------------------------------------------


def view_rotations() -> list[np.ndarray]:
    """Rotations (see ``perspective.perspective_pixel_to_direction``) of the default views: eight
    around the horizon every 45 degrees, one straight up and one straight down."""
    views = [sphere.yaw_matrix(k * math.pi / 4.0) for k in range(8)]
    views.append(sphere.axis_angle_matrix(np.array([0.0, 1.0, 0.0]), -math.pi / 2.0))  # up
    views.append(sphere.axis_angle_matrix(np.array([0.0, 1.0, 0.0]), math.pi / 2.0))  # down
    return views


@functools.lru_cache(maxsize=8)
def _view_maps(in_hw: tuple[int, int], size: int, fov_deg: float) -> list[tuple]:
    """Fixed-point ``cv2.remap`` maps of the default views for a panorama padded by 1 pixel."""
    maps = []
    for rotation in view_rotations():
        map_u, map_v = perspective.perspective_map(rotation, fov_deg, (size, size), in_hw, pad=1)
        maps.append(cv2.convertMaps(map_u, map_v, cv2.CV_16SC2))
    return maps


@dataclass(frozen=True)
class LineImage:
    """The grey uint8 panorama (H x 2H, H <= ``MAX_HEIGHT``) that ``detect_segments`` samples
    its views from, as ``line_image`` makes it."""

    grey: np.ndarray


def level_percentiles(grey: np.ndarray) -> tuple[float, float]:
    """The grey levels at ``STRETCH_PERCENTILES`` of a uint8 image (NumPy's linear
    percentiles, from its histogram)."""
    counts = np.cumsum(np.bincount(grey.ravel(), minlength=256))
    last = int(counts[-1]) - 1
    levels = []
    for q in STRETCH_PERCENTILES:
        position = q / 100.0 * last
        below = math.floor(position)
        lower, upper = np.searchsorted(counts, [below, min(below + 1, last)], side="right")
        levels.append(float(lower) + (position - below) * float(upper - lower))
    return levels[0], levels[1]


def stretch_levels(grey: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``grey`` (uint8) with the levels ``lo`` and ``hi`` mapped to 0 and 255, linearly,
    clipped; as it is when they are within one level."""
    if hi - lo < 1.0:
        return grey
    table = (np.arange(256, dtype=np.float64) - lo) * (255.0 / (hi - lo)) + 0.5
    return cv2.LUT(grey, np.clip(table, 0, 255).astype(np.uint8))


def line_image(image: np.ndarray) -> LineImage:
    """The image ``detect_segments`` detects lines in: ``image`` (grey, RGB or RGBA, uint8,
    uint16 or float32, H x 2H) in grey, area-shrunk to at most ``MAX_HEIGHT`` rows. An
    underexposed one (its upper percentile level under ``UNDEREXPOSED_LEVEL``) gets its
    contrast back: its ``level_percentiles`` stretched to 0 and 255, then smoothed by a
    Gaussian of ``SMOOTHING_SIGMA_PX`` against the noise the stretch raises. A caller that runs
    the detection in parts makes it once."""
    resample.check_equirect(image)
    if image.ndim == 2 and image.dtype == np.uint8:
        grey = image
    else:
        grey = cv2.cvtColor(pixels.to_rgb8(image), cv2.COLOR_RGB2GRAY)
    if grey.shape[0] > MAX_HEIGHT:
        grey = pixels.resize_image(grey, (MAX_HEIGHT, 2 * MAX_HEIGHT))
    lo, hi = level_percentiles(grey)
    if hi < UNDEREXPOSED_LEVEL:
        grey = cv2.GaussianBlur(stretch_levels(grey, lo, hi), (0, 0), SMOOTHING_SIGMA_PX)
    return LineImage(grey)


def _along_border(lines: np.ndarray, size: int) -> np.ndarray:
    """Which segments (x1, y1, x2, y2 in view pixels) run along one border of a ``size`` view:
    both ends within ``BORDER_PX`` of it. There the image gradient is one-sided and LSD places
    the line up to a pixel off; the neighbouring view, whose centre that border is, sees it."""
    x, y = lines[:, [0, 2]], lines[:, [1, 3]]
    far = size - 1 - BORDER_PX
    return (
        np.all(x < BORDER_PX, axis=1)
        | np.all(x > far, axis=1)
        | np.all(y < BORDER_PX, axis=1)
        | np.all(y > far, axis=1)
    )


def detect_segments(
    image: np.ndarray | LineImage,
    view_size: int = VIEW_SIZE,
    fov_deg: float = VIEW_FOV_DEG,
    min_length_px: float = MIN_SEGMENT_PX,
    views: slice = slice(None),
) -> LineSegments:
    """Line segments of an equirectangular panorama as great circles (see ``LineSegments``).

    ``image``: H x 2H, grey or RGB(A), uint8/uint16/float32, or its ``line_image``. Its line
    image (grey, at most 1024 x 512, stretched if underexposed) is sampled into ten
    ``view_size`` pinhole views of ``fov_deg`` (``view_rotations``) by the rotation core;
    OpenCV's line segment detector (scale 1, so its coordinates follow the
    pixel-centres-at-integers convention) runs on each and segments shorter than
    ``min_length_px`` view pixels and those along a view's border are dropped. The views overlap
    (every horizon direction is in two of them), so a segment may be reported twice.
    ``views``: which of the ten views (``LineSegments.concatenate`` of the segments of
    consecutive slices is the segments of all of them, exactly).
    """
    grey = (image if isinstance(image, LineImage) else line_image(image)).grey
    padded = resample.pad_for_sampling(grey, 1)
    lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD, 1.0)
    starts, ends = [np.zeros((0, 3))], [np.zeros((0, 3))]
    maps = _view_maps(grey.shape, int(view_size), float(fov_deg))
    for rotation, (map_a, map_b) in list(zip(view_rotations(), maps, strict=True))[views]:
        view = cv2.remap(padded, map_a, map_b, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        lines = lsd.detect(view)[0]
        if lines is None:
            continue
        lines = lines.reshape(-1, 4).astype(np.float64)
        keep = np.hypot(lines[:, 2] - lines[:, 0], lines[:, 3] - lines[:, 1]) >= min_length_px
        keep &= ~_along_border(lines, view_size)
        lines = lines[keep]
        if len(lines) == 0:
            continue
        directions = perspective.perspective_pixel_to_direction(
            lines[:, [0, 2]], lines[:, [1, 3]], rotation, fov_deg, view_size, view_size
        )
        starts.append(directions[:, 0])
        ends.append(directions[:, 1])
    return LineSegments.from_endpoints(np.concatenate(starts), np.concatenate(ends))


# --------------------------------------------------------------------------------------------
# Vanishing points
# --------------------------------------------------------------------------------------------


def _residual_deg(normals: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle in degrees between direction ``v`` and each segment's great circle."""
    return np.degrees(np.arcsin(np.clip(np.abs(normals @ v), 0.0, 1.0)))


def _orient(v: np.ndarray, v0: np.ndarray) -> np.ndarray:
    v = v / np.linalg.norm(v)
    return -v if float(v @ v0) < 0 else v


def _candidates(
    normals: np.ndarray, weights: np.ndarray, v0: np.ndarray, max_deviation_deg: float
) -> list[np.ndarray]:
    """Pairwise intersections of long segments, within the gate of ``v0`` (and v0 itself),
    best (length-weighted, truncated quadratic) segment support first: up to
    ``_RIVAL_CANDIDATES`` of them, each at least ``_RIVAL_SEPARATION_DEG`` from those before;
    empty if none has support."""
    top = np.argsort(-weights)[:_CANDIDATE_SEGMENTS]
    i, j = np.triu_indices(len(top), k=1)
    cand = np.cross(normals[top[i]], normals[top[j]])
    norm = np.linalg.norm(cand, axis=1)
    ok = norm > math.sin(math.radians(5.0))  # nearly the same great circle: no intersection
    cand = cand[ok] / norm[ok, None]
    cand *= np.sign(cand @ v0)[:, None] + (cand @ v0 == 0)[:, None]
    cand = cand[cand @ v0 >= math.cos(math.radians(max_deviation_deg))]
    cand = np.concatenate([cand, v0[None]])  # v0 itself is a candidate too
    tol = math.sin(math.radians(_SCORE_TOLERANCE_DEG))
    support = cand @ normals.T  # then, in place: w * max(0, 1 - (n . c / tol)^2)
    support /= tol
    np.square(support, out=support)
    np.subtract(1.0, support, out=support)
    np.clip(support, 0.0, None, out=support)
    support *= weights
    score = support.sum(axis=1)
    order = np.argsort(-score)
    order = order[score[order] > 0]
    chosen: list[np.ndarray] = []
    while len(order) and len(chosen) < _RIVAL_CANDIDATES:  # greedy, best first, kept apart
        chosen.append(cand[order[0]])
        order = order[(cand[order] * chosen[-1]).sum(axis=1) < _RIVAL_SEPARATION_COS]
    return chosen


def _frame(
    segments: LineSegments, normals: np.ndarray, weights: np.ndarray, v: np.ndarray
) -> tuple[float, tuple[float, float] | None]:
    """(segment length in degrees that a frame with vertical ``v`` explains, its
    ``manhattan_axes``): the gated segments within ``_INLIER_DEG`` of v plus the Manhattan
    support of its horizontal axes."""
    vertical = float(weights[_residual_deg(normals, v) < _INLIER_DEG].sum())
    axes = manhattan_axes(segments, v)
    return math.degrees(vertical) + (0.0 if axes is None else axes[1]), axes


def _polish(normals: np.ndarray, weights: np.ndarray, v: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """Iteratively reweighted least squares, min sum w rho(n . v) over unit v, with Cauchy
    weights and a residual gate shrinking from 3 to 1 degrees."""
    for gate_deg, scale_deg in ((3.0, 1.0), (2.0, 0.6), (1.5, 0.4), (1.0, 0.3), (1.0, 0.3)):
        r = _residual_deg(normals, v)
        w = weights * (r < gate_deg) / (1.0 + (r / scale_deg) ** 2)
        if np.count_nonzero(w) < 3:
            break
        scatter = (normals * w[:, None]).T @ normals
        _, vectors = np.linalg.eigh(scatter)
        v = _orient(vectors[:, 0], v0)
    return v


def azimuth_sectors(
    midpoints: np.ndarray, v: np.ndarray, weights: np.ndarray | None = None, sectors: int = 8
) -> np.ndarray:
    """Per azimuth sector around ``v`` (``sectors`` equal sectors), the total weight of the
    directions ``midpoints`` (N, 3) that fall into it, shape (sectors,). Directions within 1
    degree of +-v have no azimuth and count nowhere."""
    v = sphere.as_unit_vector(v)
    e1 = np.cross(v, [1.0, 0.0, 0.0] if abs(v[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(v, e1)
    x, y = midpoints @ e1, midpoints @ e2
    w = np.ones(len(midpoints)) if weights is None else np.asarray(weights, dtype=np.float64)
    has_azimuth = np.hypot(x, y) > math.sin(math.radians(1.0))
    index = np.floor((np.arctan2(y, x) + math.pi) / (2.0 * math.pi) * sectors).astype(int)
    index = np.clip(index, 0, sectors - 1)
    return np.bincount(index[has_azimuth], w[has_azimuth], minlength=sectors)


def distinct_lines(midpoints: np.ndarray, v: np.ndarray, bin_deg: float = LINE_BIN_DEG) -> int:
    """How many distinct great circles through ``v`` hold the directions ``midpoints`` (N, 3):
    the occupied ``bin_deg`` bins of their azimuth about ``v`` modulo 180 degrees (a great
    circle through v has one azimuth, its two halves 180 degrees apart)."""
    v = sphere.as_unit_vector(v)
    e1 = np.cross(v, [1.0, 0.0, 0.0] if abs(v[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(v, e1)
    x, y = midpoints @ e1, midpoints @ e2
    has_azimuth = np.hypot(x, y) > math.sin(math.radians(1.0))
    azimuth = np.degrees(np.arctan2(y[has_azimuth], x[has_azimuth])) % 180.0
    return len(np.unique(np.floor(azimuth / bin_deg).astype(int)))


def line_confidence(
    inlier_length_rad: float, coverage: int, residual_deg: float, support_share: float, lines: int
) -> float:
    """Strength in [0, 1] of vertical line evidence: saturating in the inliers' total angular
    length (0.63 at 10 radians), rising with the covered azimuth sectors (full at 6 of 8),
    the distinct lines (full at 20) and the support share (full at 0.5), falling with the RMS
    residual (0.5 at 0.5 degrees)."""
    if not math.isfinite(residual_deg):
        return 0.0
    length = 1.0 - math.exp(-inlier_length_rad / 10.0)
    spread = min(1.0, max(0, coverage - 1) / 5.0) * min(1.0, lines / 20.0)
    share = min(1.0, support_share / 0.5)
    fit = 1.0 / (1.0 + (residual_deg / 0.5) ** 2)
    return float(np.clip(length * spread * share * fit, 0.0, 1.0))


def refine_upright(
    image: np.ndarray | None,
    v0: np.ndarray | list[float] | tuple[float, ...],
    max_deviation_deg: float = 30.0,
    min_inliers: int = 20,
    min_inlier_length_deg: float = 90.0,
    min_sectors: int = 3,
    min_support_share: float = 0.35,
    min_lines: int = 12,
    min_manhattan_deg: float = MIN_MANHATTAN_DEG,
    min_converging_lines: float = MIN_CONVERGING_LINES,
    segments: LineSegments | None = None,
) -> Refinement:
    """Sharpen the learned up vector ``v0`` with the panorama's vertical vanishing point.

    ``image``: H x 2H panorama, grey or RGB(A), uint8/uint16/float32, in the frame of ``v0``;
    ``v0``: the prior up vector (any length; its sign decides up against down). The vertical
    is searched within ``max_deviation_deg`` of v0 and accepted with at least ``min_inliers``
    inlier segments (within 1 degree of it) of total angular length ``min_inlier_length_deg``
    covering at least ``min_sectors`` of 8 azimuth sectors around it on at least ``min_lines``
    distinct great circles (``distinct_lines``), and only if at least
    ``min_support_share`` of the long segments within the gate of v0 are inliers (accidental
    intersections of unrelated segments have little support among long segments, a true
    vanishing point has a large share; see ``Refinement.support_share``) or the candidate's
    Manhattan support (``manhattan_axes``) is at least ``min_manhattan_deg`` or its inliers lie
    on at least ``min_converging_lines`` distinct great circles covering ``CONVERGING_SECTORS``
    sectors; otherwise v0 is kept (normalised), ``refined`` is False and ``reason`` says why.
    The result always has a positive dot product with v0 and, when refined, lies within
    ``max_deviation_deg`` of it.
    ``segments`` may pass ``detect_segments(image)`` computed before (``image`` may then be
    None).
    """
    v0 = sphere.as_unit_vector(v0)
    if segments is None:
        if image is None:
            raise ValueError("refine_upright needs the image or its segments")
        segments = detect_segments(image)
    gate = math.sin(math.radians(max_deviation_deg))
    keep = np.abs(segments.normals @ v0) < gate
    normals, weights = segments.normals[keep], segments.lengths[keep]
    mids = segments.midpoints[keep]

    def fallback(reason: str, **evidence: float) -> Refinement:
        return Refinement(
            v0,
            False,
            int(evidence.get("inliers", 0)),
            int(evidence.get("coverage", 0)),
            float(evidence.get("residual", math.nan)),
            reason,
            float(evidence.get("confidence", 0.0)),
            float(evidence.get("correction", math.nan)),
            float(evidence.get("share", 0.0)),
            int(evidence.get("lines", 0)),
            float(evidence.get("manhattan", 0.0)),
        )

    if len(normals) < max(3, min_inliers):
        return fallback(f"too few line segments near the prior's vertical ({len(normals)})")
    starts = _candidates(normals, weights, v0, max_deviation_deg)
    if not starts:
        return fallback("no vanishing point supported within the gate")
    v = _polish(normals, weights, starts[0], v0)
    frame, axes = _frame(segments, normals, weights, v)
    for start in starts[1:]:  # another line family near v0 wins only by explaining much more
        rival = _polish(normals, weights, start, v0)
        rival_frame, rival_axes = _frame(segments, normals, weights, rival)
        if float(rival @ v) < _RIVAL_SEPARATION_COS and rival_frame > _RIVAL_MARGIN * frame:
            v, frame, axes = rival, rival_frame, rival_axes
    r = _residual_deg(normals, v)
    inlier = r < _INLIER_DEG
    count = int(np.count_nonzero(inlier))
    length = float(weights[inlier].sum())
    residual = (
        float(np.sqrt(np.sum(weights[inlier] * r[inlier] ** 2) / length)) if count else math.nan
    )
    coverage = int(np.count_nonzero(azimuth_sectors(mids[inlier], v, weights[inlier]) > 0))
    long = weights >= math.radians(LONG_SEGMENT_DEG)
    share = float(np.count_nonzero(inlier & long) / max(1, np.count_nonzero(long)))
    lines = distinct_lines(mids[inlier], v)
    correction = float(sphere.angular_error_deg(v, v0))
    evidence = {
        "inliers": count,
        "coverage": coverage,
        "residual": residual,
        "confidence": line_confidence(length, coverage, residual, share, lines),
        "correction": correction,
        "share": share,
        "lines": lines,
        "manhattan": 0.0 if axes is None else axes[1],
    }
    if count < min_inliers or math.degrees(length) < min_inlier_length_deg:
        return fallback(
            f"weak vertical line evidence ({count} inliers, {math.degrees(length):.0f} degrees)",
            **evidence,
        )
    if coverage < min_sectors:
        return fallback(f"vertical lines cover {coverage} of 8 azimuth sectors", **evidence)
    if lines < min_lines:
        return fallback(f"inliers lie on only {lines} distinct great circles", **evidence)
    converging = lines >= min_converging_lines and coverage >= CONVERGING_SECTORS
    if share < min_support_share and evidence["manhattan"] < min_manhattan_deg and not converging:
        return fallback(
            f"vertical lines are {share:.0%} of the long segments near the prior, "
            f"{evidence['manhattan']:.0f} degrees of segments meet at horizontal vanishing points, "
            f"and {lines} distinct lines converge on it",
            **evidence,
        )
    if correction > max_deviation_deg:
        return fallback(f"vertical {correction:.1f} degrees from the prior", **evidence)
    return Refinement(
        v,
        True,
        count,
        coverage,
        residual,
        "refined",
        evidence["confidence"],
        correction,
        share,
        lines,
        evidence["manhattan"],
    )


# --------------------------------------------------------------------------------------------
# Horizon lines
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HorizonLines:
    """Segments on one great circle near the horizon of an up vector: a sea or plain's far
    horizon, or edges at the camera's height. ``vector``: the circle's unit normal (the up
    vector it gives), signed like the prior; ``length_deg``: the inliers' total angular
    length; ``sectors``: the 8 azimuth sectors about ``vector`` they occupy; ``segments``:
    how many."""

    vector: np.ndarray
    length_deg: float
    sectors: int
    segments: int


def horizon_lines(
    segments: LineSegments,
    v0: np.ndarray,
    gate_deg: float = 15.0,
    inlier_deg: float = 1.0,
) -> HorizonLines | None:
    """The great circle near the horizon of ``v0`` that the most segment length lies on:
    among the segments whose normals are within ``gate_deg`` of ``v0`` (up to sign), the
    normal of one of the ``_CANDIDATE_SEGMENTS`` longest that most length lies within
    ``inlier_deg`` of, refined three times to its inliers' length-weighted mean normal.
    None with fewer than two segments in the gate."""
    v0 = sphere.as_unit_vector(v0)
    normals = segments.normals * np.sign(segments.normals @ v0)[:, None]
    keep = normals @ v0 > math.cos(math.radians(gate_deg))
    if np.count_nonzero(keep) < 2:
        return None
    normals, weights, mids = normals[keep], segments.lengths[keep], segments.midpoints[keep]
    tolerance = math.cos(math.radians(inlier_deg))
    best, inliers = -1.0, None
    for i in np.argsort(-weights)[:_CANDIDATE_SEGMENTS]:
        near = normals @ normals[i] > tolerance
        if weights[near].sum() > best:
            best, inliers = float(weights[near].sum()), near
    for _ in range(3):
        vector = sphere.as_unit_vector((normals[inliers] * weights[inliers, None]).sum(axis=0))
        near = normals @ vector > tolerance
        if not near.any():
            break
        inliers = near
    sectors = int(np.count_nonzero(azimuth_sectors(mids[inliers], vector, weights[inliers]) > 0))
    length = math.degrees(float(weights[inliers].sum()))
    return HorizonLines(vector, length, sectors, int(np.count_nonzero(inliers)))


# --------------------------------------------------------------------------------------------
# Manhattan yaw
# --------------------------------------------------------------------------------------------


def manhattan_axes(
    segments: LineSegments, v: np.ndarray | list[float] | tuple[float, ...]
) -> tuple[float, float] | None:
    """(yaw, support) of the horizontal room axes of a panorama whose up vector is ``v``.

    In the aligned panorama ``rotate(image, align_rotation(v))`` the horizontal vanishing
    points of a Manhattan scene lie at longitudes yaw + k * 90 degrees; yaw is in [-45, 45).
    Each non-vertical segment votes for the horizontal direction its great circle passes
    through (weighted by length and by how steep the great circle is); the dominant direction
    modulo 90 degrees is found on a histogram and polished by a weighted circular mean.
    ``support``: the total angular length, degrees, of the segments whose great circles pass
    within 1 degree of one of the axes. None when no segment votes.
    """
    n = segments.normals @ sphere.align_rotation(sphere.as_unit_vector(v)).T  # the aligned frame
    horizontal = np.hypot(n[:, 0], n[:, 1])
    keep = (np.abs(n[:, 2]) > math.sin(math.radians(5.0))) & (horizontal > 0.2)
    if not np.any(keep):
        return None
    n, lengths, steep = n[keep], segments.lengths[keep], horizontal[keep]
    theta = np.arctan2(n[:, 0], -n[:, 1])  # the horizontal direction (cos t, sin t, 0) ⟂ n
    phase = np.mod(4.0 * theta, 2.0 * math.pi)  # modulo 90 degrees, as a full turn
    weights = lengths * steep**2
    bins = 720
    hist = np.bincount((phase / (2.0 * math.pi) * bins).astype(int) % bins, weights, bins)
    kernel = np.exp(-0.5 * (np.arange(-8, 9) / 3.0) ** 2)
    smooth = np.convolve(np.concatenate([hist[-8:], hist, hist[:8]]), kernel, mode="valid")
    peak = (np.argmax(smooth) + 0.5) / bins * 2.0 * math.pi
    for tolerance_deg in (2.0, 1.0):  # on theta, i.e. 4x this on the phase
        delta = np.angle(np.exp(1j * (phase - peak)))
        near = np.abs(delta) < math.radians(4.0 * tolerance_deg)
        if not np.any(near):
            return None
        peak = peak + float(np.angle(np.sum(weights[near] * np.exp(1j * delta[near]))))
    yaw = -math.degrees(peak / 4.0)  # longitude of (cos t, sin t, 0) is -t
    return float((yaw + 45.0) % 90.0 - 45.0), math.degrees(float(lengths[near].sum()))


def room_axes(
    segments: LineSegments, v: np.ndarray | list[float] | tuple[float, ...]
) -> list[np.ndarray] | None:
    """The three axes of the room frame with vertical ``v``: [v, and its two horizontal
    vanishing directions (``manhattan_axes``)], unit vectors in the input's frame; None when
    no segment votes for a horizontal axis."""
    v = sphere.as_unit_vector(v)
    axes = manhattan_axes(segments, v)
    if axes is None:
        return None
    to_input = sphere.align_rotation(v).T
    yaw = math.radians(axes[0])
    return [v] + [
        to_input @ sphere.lonlat_to_direction(yaw + turn, 0.0) for turn in (0.0, math.pi / 2)
    ]


def manhattan_yaw(
    image: np.ndarray | None,
    v: np.ndarray | list[float] | tuple[float, ...],
    segments: LineSegments | None = None,
    min_support_deg: float = 60.0,
) -> float | None:
    """Longitude in degrees, in [-45, 45), of a horizontal room axis in the aligned panorama.

    ``v``: the (refined) up vector of ``image``; ``rotate(aligned, yaw_matrix(radians(yaw)))``
    faces a wall (see ``manhattan_axes``, on ``segments`` or the image's own). None when fewer
    than ``min_support_deg`` degrees of segment length agree within 1 degree.
    """
    if segments is None:
        if image is None:
            raise ValueError("manhattan_yaw needs the image or its segments")
        segments = detect_segments(image)
    axes = manhattan_axes(segments, v)
    if axes is None or axes[1] < min_support_deg:
        return None
    return axes[0]


__all__ = [
    "HorizonLines",
    "LineImage",
    "LineSegments",
    "Refinement",
    "azimuth_sectors",
    "detect_segments",
    "distinct_lines",
    "horizon_lines",
    "level_percentiles",
    "line_confidence",
    "line_image",
    "manhattan_axes",
    "manhattan_yaw",
    "refine_upright",
    "room_axes",
    "view_rotations",
]
