"""Where depth really jumps: the edges of a grid of depths that break the surfaces on both sides.

Along a line of the grid the inverse depth w = 1 / d of a plane changes smoothly with the
direction, so each value is well predicted from the two before it, w_b ~ 2 w_a - w_prev,
even where the plane is seen at a grazing angle (a floor or a ceiling near the horizon), where
neighbouring depths differ a lot. An edge (a, b) of the grid is a jump where its two depths
differ by more than ``JUMP_RATIO`` (a step that large is a plane seen within a few degrees of
edge-on at most: cut, even where a model's blur made it a ramp), or by more than
``MAX_DEPTH_RATIO`` where the prediction fails by more than
``PLANE_TOLERANCE`` of w from both sides (from a and the value before it, and from b and the
value after it), or where a or b is invalid (0). A thin object one sample wide breaks both of
its edges; a depth ramp that is a plane breaks neither. A jump spread over two steps (a value
half way, left by a model's blur or a resampling) is found by the same test between every
other value, and its larger step is cut. A prediction that needs a value that
is invalid or beyond the grid's end fails (with neither side to predict from, the depth
ratio alone decides).
"""

from __future__ import annotations

import numpy as np

MAX_DEPTH_RATIO = 1.08  # two depths closer than this never make a jump
PLANE_TOLERANCE = 0.04  # of w: a prediction this far off breaks the surface


def _jumps_along(w: np.ndarray, wrap: bool, tolerance: float = PLANE_TOLERANCE) -> np.ndarray:
    """Jumps between each element and the next along the last axis of inverse depths ``w``
    (nan where invalid): (..., n) with ``wrap`` (the last element's next is the first),
    else (..., n - 1); ``tolerance``: of w, for the predictions."""
    if wrap:
        prev, a = np.roll(w, 1, axis=-1), w
        b, after = np.roll(w, -1, axis=-1), np.roll(w, -2, axis=-1)
    else:
        pad = np.full((*w.shape[:-1], 1), np.nan, w.dtype)
        prev = np.concatenate([pad, w[..., :-2]], axis=-1)
        a, b = w[..., :-1], w[..., 1:]
        after = np.concatenate([w[..., 2:], pad], axis=-1)
    with np.errstate(invalid="ignore"):
        scale = np.fmax(a, b)
        invalid = ~(np.isfinite(a) & np.isfinite(b))
        step = scale > MAX_DEPTH_RATIO * np.fmin(a, b)
        forward = ~(np.abs(b - (2 * a - prev)) <= tolerance * scale)
        backward = ~(np.abs(a - (2 * b - after)) <= tolerance * scale)
    return invalid | (step & forward & backward)


def _jumps(w: np.ndarray, wrap: bool) -> np.ndarray:
    """``_jumps_along`` between neighbours, and where a jump is spread over two steps (one
    value half way, as a model's or a resampling's blur leaves it): the same test between
    every other value, its larger step cut."""
    out = _jumps_along(w, wrap)
    n = w.shape[-1]
    wrap_pairs = wrap and n % 2 == 0
    for offset in (0, 1):
        # between k and k + 2: a plane's curve mispredicts four times as much at twice the step
        spread = _jumps_along(w[..., offset::2], wrap_pairs, 4 * PLANE_TOLERANCE)
        k = offset + 2 * np.arange(spread.shape[-1])
        k = k[k + 2 < n + (n if wrap_pairs else 0)]
        spread = spread[..., : len(k)]
        first, second = k % n, (k + 1) % n
        with np.errstate(invalid="ignore"):
            larger_first = np.abs(w[..., second] - w[..., first]) >= np.abs(
                w[..., (k + 2) % n] - w[..., second]
            )
        out[..., first] |= spread & larger_first
        out[..., second % out.shape[-1]] |= spread & ~larger_first & (second < out.shape[-1])
    return out


def inverse_depth(depth: np.ndarray) -> np.ndarray:
    """1 / depth as float64, nan where the depth is invalid (0 or not finite)."""
    d = np.asarray(depth, np.float64)
    with np.errstate(divide="ignore"):
        return np.where((d > 0) & np.isfinite(d), 1.0 / d, np.nan)


def depth_jumps(depth: np.ndarray, wrap_columns: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The jumps (module docstring) of a grid of depths (H, W), 0 = invalid: ``across``, (H, W)
    bool, between each value and the one to its right (the last column's right neighbour is
    the first with ``wrap_columns``, as around a panorama; (H, W - 1) without), and
    ``down``, (H - 1, W), between each value and the one below."""
    w = inverse_depth(depth)
    return _jumps(w, wrap_columns), _jumps(w.T, False).T


def flying(depth: np.ndarray, wrap_columns: bool = True) -> np.ndarray:
    """(H, W) bool: the values that float between two surfaces, a jump on each side along a row
    or a column with the value between its two neighbours (a thin thing in front of both, or
    a gap behind both, is no flying value)."""
    w = inverse_depth(depth)
    across, down = depth_jumps(depth, wrap_columns)
    out = np.zeros(depth.shape, bool)
    if wrap_columns:
        left, right = np.roll(across, 1, axis=1), across
        before, after = np.roll(w, 1, axis=1), np.roll(w, -1, axis=1)
        with np.errstate(invalid="ignore"):
            out |= left & right & ((w - before) * (after - w) > 0)
    else:
        with np.errstate(invalid="ignore"):
            between = (w[:, 1:-1] - w[:, :-2]) * (w[:, 2:] - w[:, 1:-1]) > 0
        out[:, 1:-1] |= across[:, :-1] & across[:, 1:] & between
    with np.errstate(invalid="ignore"):
        between = (w[1:-1] - w[:-2]) * (w[2:] - w[1:-1]) > 0
    out[1:-1] |= down[:-1] & down[1:] & between
    return out & np.isfinite(w)
