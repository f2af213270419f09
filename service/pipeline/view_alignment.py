"""Making a depth model's views one depth: each view's unknown scale (and shift) solved jointly
and robustly on the views' overlaps, the shift's gauge fixed by the floor.

View ``i`` gives a raw output y at each pixel. With its unknowns (a_i, b_i), the value along
the ray is r = (a_i y + b_i) k(p), where k is the cosine between the pixel's ray and the
optical axis for an inverse planar depth (1 / distance = cos / z), its inverse for a planar
depth (distance = z / cos), and 1 for an output along the ray. Then r = lambda / distance for
inverse outputs and r = lambda * distance for depths, one unknown lambda for every view. The
rows of one sparse linear least-squares problem in the unknowns:

- overlaps: r_i(p) - r_j(p) = 0 wherever views i and j see the same direction
  (``geometry.view_sets.overlaps``), relative to the values' size;
- the floor, for affine outputs: in the gravity-aligned frame a horizontal plane h below the
  camera is at 1 / distance = -d_z / h, so in a view looking down the raw outputs of the
  floor lie on one line y = s phi + t in phi = -d_z / k (phi = 1 / (-d_z k) for depths), and
  t = -b_i / a_i for every horizontal plane, whatever its height. A robust line fit
  (``floor_line``: RANSAC, then least squares on its inliers) gives t and its standard
  error: a row a_i t + b_i = 0;
- the gauge: the scales' mean is 1 (the scale stays relative: metres come from the floor
  afterwards, ``pipeline.metric``); a scale of a view fixed alone would let the others shrink
  towards a constant, which disagrees little on narrow overlaps. Where no view finds a
  floor, an affine output's shifts are held near 0 (``shift_source`` ``assumed_zero``).

Each row is weighed by its residual's robust spread (iteratively reweighted least squares,
Cauchy weights), so that occlusion edges, where two views disagree, do not bend the answer.
With scale invariance the shifts are 0 and only the scales are solved; with none, nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from service.geometry.view_sets import Overlaps

FLOOR_BAND_DEG = 25.0  # floor candidates look at least this far below the horizon
FLOOR_TOLERANCE = 0.03  # relative distance of a floor inlier to its line
FLOOR_MODEL_ERROR = 0.01  # of the floor's mean output: how far a view's intercept may be off
FLOOR_HYPOTHESES = 64
FLOOR_CANDIDATES = 800  # pixels per view the RANSAC tries at most, a regular subsample
FLOOR_FIT_PIXELS = 6000  # pixels per view the line is refined on at most
MIN_FLOOR_INLIERS = 60
MIN_FLOOR_SHARE = 0.2  # of a view's candidates
MIN_FLOOR_SPAN = 1.15  # the inliers' largest phi over their smallest
ITERATIONS = 4
CAUCHY = 2.385  # in units of the residuals' robust spread
MIN_SPREAD = 1e-3  # relative residuals are never trusted below 0.1%
ZERO_SHIFT_SPREAD = 0.05  # without a floor, a shift is held within 5% of the outputs' size
GAUGE_WEIGHT = 1e6  # the gauge row outweighs every other
SHIFT_SOURCES = ("floor", "assumed_zero", "none")


@dataclass(frozen=True)
class FloorLine:
    """A horizontal plane's raw outputs in one view, y = ``slope`` phi + ``intercept``, the
    intercept's standard error and the inliers' count."""

    slope: float
    intercept: float
    intercept_error: float
    inliers: int


@dataclass(frozen=True)
class ViewAlignment:
    """The views made one depth: per view ``scales`` a and ``shifts`` b (raw output
    a y + b), where the shift's gauge came from (``SHIFT_SOURCES``: the floor, held at 0 for
    want of one, or none to solve), how many views found the floor, the overlap pairs and the
    median relative disagreement of two views on their overlaps after alignment."""

    scales: np.ndarray
    shifts: np.ndarray
    shift_source: str
    floor_views: int
    pairs: int
    overlap_residual: float | None


def floor_line(y: np.ndarray, phi: np.ndarray, seed: int = 0) -> FloorLine | None:
    """The line y = s phi + t (s > 0) through the most candidates (y, phi) within
    ``FLOOR_TOLERANCE`` of s phi (RANSAC on at most ``FLOOR_CANDIDATES`` of them), refined by
    least squares on every candidate near it; None where too few lie on one line or their phi
    spans too little to pin the intercept."""
    if len(y) > FLOOR_FIT_PIXELS:
        y, phi = y[:: len(y) // FLOOR_FIT_PIXELS], phi[:: len(phi) // FLOOR_FIT_PIXELS]
    count = len(y)
    if count < MIN_FLOOR_INLIERS:
        return None
    step = max(1, count // FLOOR_CANDIDATES)
    ys, xs = y[::step], phi[::step]
    rng = np.random.default_rng(seed)
    i, j = rng.integers(0, len(ys), (2, FLOOR_HYPOTHESES))
    run = xs[j] - xs[i]
    usable = np.abs(run) > 0.05 * (xs.max() - xs.min())
    i, j, run = i[usable], j[usable], run[usable]
    if not len(run):
        return None
    slope = (ys[j] - ys[i]) / run
    intercept = ys[i] - slope * xs[i]
    positive = slope > 0
    if not positive.any():
        return None
    slope, intercept = slope[positive], intercept[positive]
    signal = slope[:, None] * xs[None]  # the part of the line that the shift does not hold
    near = np.abs(ys[None] - signal - intercept[:, None]) <= FLOOR_TOLERANCE * signal
    best = int(np.argmax(near.sum(axis=1)))
    s, t = slope[best], intercept[best]
    for _ in range(3):  # the inliers of the line among all candidates, then their line
        inliers = np.abs(y - s * phi - t) <= FLOOR_TOLERANCE * np.abs(s * phi)
        if inliers.sum() < MIN_FLOOR_INLIERS:
            return None
        s, t = np.polyfit(phi[inliers], y[inliers], 1)
    kept = int(inliers.sum())
    x = phi[inliers]
    if kept < max(MIN_FLOOR_INLIERS, MIN_FLOOR_SHARE * count) or s <= 0:
        return None
    if x.max() < MIN_FLOOR_SPAN * x.min():
        return None
    spread = np.std(y[inliers] - (s * x + t), ddof=2)
    leverage = x.mean() ** 2 / max(float(np.var(x)), 1e-24)  # of t, extrapolated to phi = 0
    # what the fit's own scatter says, and what a model's floor, never quite one plane, adds:
    # its outputs off by FLOOR_MODEL_ERROR together, extrapolated to phi = 0 like the line
    scatter = spread * math.sqrt((1.0 + leverage) / kept)
    error = math.hypot(scatter, FLOOR_MODEL_ERROR * s * x.mean() * math.sqrt(1.0 + leverage))
    return FloorLine(float(s), float(t), max(float(error), 1e-12), kept)


def floor_lines(
    values: np.ndarray,
    usable: np.ndarray,
    factor: np.ndarray | float,
    up: np.ndarray,
    inverse: bool,
) -> list[FloorLine | None]:
    """``floor_line`` of each view: raw ``values`` (N, h, w), their ``usable`` pixels,
    the ``factor`` k (a number, (h, w) or (N, h, w)) and each pixel's ``up`` component (N,
    h, w) of its direction: its cosine to the world's up."""
    below = up < -math.sin(math.radians(FLOOR_BAND_DEG))
    k = np.broadcast_to(np.asarray(factor, np.float32), values.shape[-2:]).ravel()
    out = []
    for view in range(len(values)):
        where = np.flatnonzero(below[view] & usable[view])
        y = values[view].ravel()[where].astype(np.float64)
        down = -up[view].ravel()[where].astype(np.float64)
        kk = k[where].astype(np.float64)
        phi = down / kk if inverse else 1.0 / (down * kk)
        out.append(floor_line(y, phi, seed=view))
    return out


def _sample(flat: np.ndarray, index: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Bilinear samples (float64) of a flat array at four ``index`` es with ``weight`` s."""
    return np.sum(flat[index].astype(np.float64) * weight, axis=1)


def align_views(
    values: np.ndarray,
    usable: np.ndarray,
    factor: np.ndarray | float,
    up: np.ndarray,
    invariance: str,
    inverse: bool,
    overlaps: Overlaps | None = None,
) -> ViewAlignment:
    """Solve each view's scale (and shift, for an ``affine`` ``invariance``) of raw
    ``values`` (N, h, w) with their ``usable`` pixels, the ray ``factor`` k (a number or
    (h, w)), each pixel's ``up`` component (N, h, w): the cosine of its direction to the
    world's up, and the views' ``overlaps`` (module docstring)."""
    count = len(values)
    ones, zeros = np.ones(count), np.zeros(count)
    pairs = 0 if overlaps is None else overlaps.pairs
    if invariance == "none":
        return ViewAlignment(ones, zeros, "none", 0, pairs, None)
    affine = invariance == "affine"
    lines = floor_lines(values, usable, factor, up, inverse) if affine else [None] * count
    found = [v for v, line in enumerate(lines) if line is not None]
    rows = _overlap_rows(values, usable, factor, overlaps)
    # each view's typical output, from every 16th pixel
    sample = [v.ravel()[u.ravel()][::16] for v, u in zip(values, usable, strict=True)]
    size = np.array([np.median(np.abs(x)) if x.size else 1.0 for x in sample])
    views_in_rows = set() if rows is None else {*rows[0].tolist(), *rows[1].tolist()}
    reached = sorted(views_in_rows | set(found))
    if not reached:
        return ViewAlignment(ones, zeros, "assumed_zero" if affine else "none", 0, pairs, None)
    scales, shifts = ones.copy(), zeros.copy()
    # Rows are weighed by the size of their values at the first solution and then keep those
    # weights (only the robust factor changes): weights that followed the solution would
    # reward shrinking every view but the reference towards 0.
    norm, view_size = None, ones
    for iteration in range(ITERATIONS):
        blocks = []
        if rows is not None:
            first, second, y1, k1, y2, k2, starts = rows
            r1 = (scales[first] * y1 + shifts[first]) * k1
            r2 = (scales[second] * y2 + shifts[second]) * k2
            if norm is None or iteration == 1:
                size_now = (np.abs(r1) + np.abs(r2)) / 2.0
                norm = size_now if norm is None else np.maximum(size_now, 0.25 * norm)
                norm = np.maximum(norm, 1e-12)
            relative = (r1 - r2) / norm
            spread = max(1.4826 * float(np.median(np.abs(relative))), MIN_SPREAD)
            robust = 1.0 if iteration == 0 else 1.0 / (1.0 + (relative / (CAUCHY * spread)) ** 2)
            i, j = first[starts], second[starts]
            if affine:
                columns = np.stack([i, count + i, j, count + j], 1)
                coefficients = np.stack([y1 * k1, k1, -y2 * k2, -k2], 1)
            else:
                columns = np.stack([i, j], 1)
                coefficients = np.stack([y1 * k1, -y2 * k2], 1)
            weight = robust / (norm * (1.0 if iteration == 0 else spread)) ** 2
            blocks.append((columns, starts, coefficients, np.zeros(len(first)), weight))
        if iteration == 1:
            view_size = np.maximum(np.abs(scales), 0.25)
        if affine:
            for view in range(count):
                line = lines[view]
                if line is not None:  # a_v t + b_v = 0, in units of its standard error
                    sigma = view_size[view] * line.intercept_error
                    coefficient = [line.intercept, 1.0]
                elif not found:  # no floor anywhere: b_v held near 0
                    sigma = ZERO_SHIFT_SPREAD * view_size[view] * size[view]
                    coefficient = [0.0, 1.0]
                else:
                    continue
                blocks.append(_row([view, count + view], coefficient, 0.0, sigma))
        # the gauge: the mean scale of the views that any row reaches is 1 (the depth keeps
        # the size of the model's output); a view no row reaches keeps scale 1
        gauge_sigma = 1.0 / math.sqrt(GAUGE_WEIGHT)
        blocks.append(_row(reached, [1.0] * len(reached), float(len(reached)), gauge_sigma))
        solution = _solve(blocks, count, affine)
        if solution is None:
            break
        scales = solution[:count]
        shifts = solution[count:] if affine else zeros
    residual = None
    if rows is not None:
        first, second, y1, k1, y2, k2, _ = rows
        r1 = (scales[first] * y1 + shifts[first]) * k1
        r2 = (scales[second] * y2 + shifts[second]) * k2
        residual = float(
            np.median(np.abs(r1 - r2) / np.maximum((np.abs(r1) + np.abs(r2)) / 2, 1e-12))
        )
    source = ("floor" if found else "assumed_zero") if affine else "none"
    return ViewAlignment(scales, shifts, source, len(found), pairs, residual)


def _overlap_rows(
    values: np.ndarray,
    usable: np.ndarray,
    factor: np.ndarray | float,
    overlaps: Overlaps | None,
) -> tuple[np.ndarray, ...] | None:
    """(first view, second view, their raw values and factors) at every overlap sample where
    both are usable (bilinear), and where each pair of views' samples start (they come pair
    by pair); None without overlaps."""
    if overlaps is None:
        return None
    flat, good = values.ravel(), usable.ravel()
    pixels = values.shape[1] * values.shape[2]
    k = np.broadcast_to(np.asarray(factor, np.float32), values.shape[-2:]).ravel()
    both = good[overlaps.first_index].all(axis=1) & good[overlaps.second_index].all(axis=1)
    if both.sum() < 2:
        return None
    first, second = overlaps.first[both], overlaps.second[both]
    one = (overlaps.first_index[both], overlaps.first_weight[both])
    two = (overlaps.second_index[both], overlaps.second_weight[both])
    one_k, two_k = (one[0] % pixels, one[1]), (two[0] % pixels, two[1])
    change = (first[1:] != first[:-1]) | (second[1:] != second[:-1])
    starts = np.concatenate([[0], np.flatnonzero(change) + 1])
    return (
        first,
        second,
        _sample(flat, *one),
        _sample(k, *one_k),
        _sample(flat, *two),
        _sample(k, *two_k),
        starts,
    )


Block = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""Rows of the least-squares problem: the unknowns (G, k) each group of rows reaches, where
each group starts (G,), and per row its coefficients (P, k), target (P,) and weight (P,)."""


def _row(columns: list[int], coefficients: list[float], target: float, sigma: float) -> Block:
    """One row, weighed by 1 / ``sigma`` squared."""
    weight = 1.0 / max(sigma, 1e-12) ** 2
    return (
        np.array([columns]),
        np.array([0]),
        np.array([coefficients], float),
        np.array([target], float),
        np.array([weight]),
    )


def _solve(blocks: list[Block], count: int, affine: bool) -> np.ndarray | None:
    """The weighted least-squares solution of the rows of ``blocks`` through the normal
    equations, each group's contribution summed at once: ``count`` scales, then as many
    shifts where ``affine``; an unknown no row reaches keeps its start (scale 1, shift 0).
    None where the system is singular."""
    unknowns = 2 * count if affine else count
    normal = np.zeros((unknowns, unknowns))
    rhs = np.zeros(unknowns)
    for columns, starts, coefficients, targets, weights in blocks:
        weighted = coefficients * weights[:, None]
        products = weighted[:, :, None] * coefficients[:, None, :]
        np.add.at(
            normal,
            (columns[:, :, None], columns[:, None, :]),
            np.add.reduceat(products, starts, axis=0),
        )
        np.add.at(rhs, columns, np.add.reduceat(weighted * targets[:, None], starts, axis=0))
    solution = np.concatenate([np.ones(count), np.zeros(unknowns - count)])
    index = np.flatnonzero(np.diag(normal) > 0)
    system = normal[np.ix_(index, index)]
    system = system + np.eye(len(index)) * 1e-15 * max(float(np.trace(system)), 1e-300)
    try:
        solution[index] = np.linalg.solve(system, rhs[index])
    except np.linalg.LinAlgError:
        return None
    return solution
