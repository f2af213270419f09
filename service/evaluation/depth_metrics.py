"""Depth error metrics of the paper's Table I (Eigen et al.), with median scaling.

The paper's metrics are means over the pixels of the equirectangular image, which weight the
sphere unevenly (a row near a pole covers cos(latitude) of the solid angle of a row at the
horizon), so they depend on the frame: the same depth errors, tilted, give another mean.
``abs_rel_sphere`` weights each pixel by its solid angle, so that it does not.
"""

from __future__ import annotations

import numpy as np

from service.geometry import sphere

METRIC_NAMES = (
    "abs_rel",
    "sq_rel",
    "rms",
    "rms_log",
    "delta1",
    "delta2",
    "delta3",
    "abs_rel_unscaled",
    "abs_rel_sphere",
)
# A depth manifest may say ``metric: true`` only when Abs Rel as predicted is within this factor
# of the median-scaled Abs Rel.
METRIC_SCALE_RATIO = 1.5


def image_metrics(
    pred: np.ndarray, gt: np.ndarray, max_depth: float | None = None, median_scaling: bool = True
) -> dict[str, float]:
    """Metrics of one depth map (H, 2H) against ground truth (metres; gt 0 = invalid, masked).

    With ``median_scaling`` the prediction is scaled by median(gt) / median(pred) over the
    valid pixels (paper Eq. 4). ``max_depth`` caps both (and masks gt beyond it).
    """
    valid = (gt > 0) & np.isfinite(gt) & (pred > 0) & np.isfinite(pred)
    if max_depth is not None:
        valid &= gt <= max_depth
    if not valid.any():
        raise ValueError("no valid ground-truth pixels to compare")
    solid_angle = np.broadcast_to(np.cos(sphere.latitudes(gt.shape[0]))[:, None], gt.shape)
    p = pred[valid].astype(np.float64)
    g = gt[valid].astype(np.float64)
    raw = p if max_depth is None else np.minimum(p, max_depth)
    abs_rel_unscaled = float(np.mean(np.abs(raw - g) / g))
    if median_scaling:
        p *= np.median(g) / np.median(p)
    if max_depth is not None:
        p = np.minimum(p, max_depth)
    ratio = np.maximum(p / g, g / p)
    abs_rel = np.abs(p - g) / g
    return {
        "abs_rel": float(np.mean(abs_rel)),
        "sq_rel": float(np.mean((p - g) ** 2 / g)),
        "rms": float(np.sqrt(np.mean((p - g) ** 2))),
        "rms_log": float(np.sqrt(np.mean((np.log(p) - np.log(g)) ** 2))),
        "delta1": float(np.mean(ratio < 1.25)),
        "delta2": float(np.mean(ratio < 1.25**2)),
        "delta3": float(np.mean(ratio < 1.25**3)),
        "abs_rel_unscaled": abs_rel_unscaled,
        "abs_rel_sphere": float(np.average(abs_rel, weights=solid_angle[valid])),
    }


def depth_metrics(
    preds: np.ndarray, gts: np.ndarray, max_depth: float | None = None, median_scaling: bool = True
) -> dict[str, float]:
    """Per-image ``image_metrics`` averaged over a batch (N, H, W)."""
    per_image = [
        image_metrics(p, g, max_depth, median_scaling) for p, g in zip(preds, gts, strict=True)
    ]
    return {name: float(np.mean([m[name] for m in per_image])) for name in METRIC_NAMES}


def global_scale(preds: np.ndarray, gts: np.ndarray) -> float:
    """The one factor that best puts predictions (N, H, W) in metres: the geometric mean over
    images of each image's median-scaling factor median(gt) / median(pred), valid pixels."""
    logs = []
    for pred, gt in zip(preds, gts, strict=True):
        valid = (gt > 0) & (pred > 0)
        logs.append(np.log(np.median(gt[valid]) / np.median(pred[valid])))
    return float(np.exp(np.mean(logs)))


def seam_ratios(
    depth: np.ndarray,
    truth: np.ndarray,
    near_border: np.ndarray,
    inside: np.ndarray,
    edge_step: float = 0.05,
) -> dict[str, float]:
    """How a depth made of views (H, 2H) changes across the views' borders against inside
    them, where the ground truth is smooth (no step of more than ``edge_step`` to a
    neighbour): ``depth``, the mean magnitude of the gradient of log depth (central
    differences, columns wrapping) on ``near_border`` pixels over the same on ``inside``
    pixels; ``relative``, that ratio over the truth's own; ``error``, the same ratio for the
    gradient of log(depth / truth), where a seam shows most plainly."""
    valid = (depth > 0) & (truth > 0) & np.isfinite(depth) & np.isfinite(truth)
    log_p = np.log(np.where(valid, depth, 1.0))
    log_g = np.log(np.where(valid, truth, 1.0))

    def gradient(x: np.ndarray) -> np.ndarray:
        dx = (np.roll(x, -1, axis=1) - np.roll(x, 1, axis=1)) / 2.0
        dy = np.zeros_like(x)
        dy[1:-1] = (x[2:] - x[:-2]) / 2.0
        return np.hypot(dx, dy)

    grad_g = gradient(log_g)
    usable = valid.copy()
    usable[[0, -1]] = False
    for axis, shift in ((0, 1), (0, -1), (1, 1), (1, -1)):
        usable &= np.roll(valid, shift, axis=axis)
    smooth = usable & (grad_g < np.log1p(edge_step))
    border, interior = smooth & near_border, smooth & inside
    if not border.any() or not interior.any():
        raise ValueError("no smooth pixels near the borders or inside the views")
    grad_p, grad_e = gradient(log_p), gradient(log_p - log_g)

    def ratio(g: np.ndarray) -> float:
        return float(g[border].mean() / g[interior].mean())

    return {
        "depth": ratio(grad_p),
        "relative": ratio(grad_p) / ratio(grad_g),
        "error": ratio(grad_e),
    }
