"""The rotation-aware depth pipeline (paper Eq. 2): D = R^-1(f_d(R(I, f_u(I))), f_u(I)).

decode -> upright estimate (or the caller's vector) -> align -> depth -> de-rotate.
With the hybrid rule, nothing is rotated when the tilt is below ``threshold_deg`` (psi).
The input is rotated at its own resolution; the depth comes back at the input's resolution,
de-rotated with the core's depth-safe resampling in a single resampling step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from service.geometry import resample, sphere
from service.inference.depth import DepthEstimator, resample_depth
from service.inference.upright import UprightEstimator
from service.pipeline.upright import UprightResult, estimate_upright


@dataclass
class PipelineResult:
    """Everything the pipeline computed.

    ``vector``: up vector of the input (unit); ``applied``: whether the image was rotated;
    ``aligned_image``: the gravity-aligned input (the input itself when not applied);
    ``model_depth``: the depth model's output for it (metres, model size); ``aligned_depth``:
    depth of the aligned image at the input's size; ``depth``: depth aligned with the input
    (de-rotated), or the aligned depth when ``derotate`` is off.
    """

    vector: np.ndarray
    tilt_deg: float
    applied: bool
    derotated: bool
    upright: UprightResult | None
    aligned_image: np.ndarray
    model_depth: np.ndarray
    depth: np.ndarray
    timings_ms: dict[str, float] = field(default_factory=dict)

    @cached_property
    def aligned_depth(self) -> np.ndarray:
        """Depth of the aligned image at the input's size (computed on first use)."""
        if not self.derotated:
            return self.depth
        return resample_depth(self.model_depth, np.eye(3), self.depth.shape)


def run_pipeline(
    image: np.ndarray,
    upright_model: UprightEstimator | None,
    depth_model: DepthEstimator,
    threshold_deg: float = 14.0,
    derotate: bool = True,
    upright: np.ndarray | None = None,
    augment: bool = True,
    refine: bool = True,
) -> PipelineResult:
    """Run the pipeline on an H x 2H panorama; ``upright`` (a caller's vector) skips f_u."""
    timings: dict[str, float] = {}
    result = None
    if upright is None:
        if upright_model is None:
            raise ValueError("an upright model or a caller's upright vector is needed")
        result = estimate_upright(image, upright_model, augment, refine)
        v = result.vector
        timings["upright"] = result.estimate.inference_ms
        timings["refine"] = result.refine_ms
    else:
        v = sphere.as_unit_vector(upright)
    tilt = sphere.tilt_deg(v)
    applied = tilt >= threshold_deg
    q = sphere.align_rotation(v) if applied else np.eye(3)

    start = time.perf_counter()
    aligned = resample.rotate(image, q) if applied else image
    timings["align"] = (time.perf_counter() - start) * 1000.0
    prediction = depth_model.predict_model_size(aligned)
    small = prediction.depth
    timings["depth"] = prediction.inference_ms

    start = time.perf_counter()
    # D(d) = D_aligned(Q d) = rotate(D_aligned, Q^T): one depth-safe resampling from model size
    derotated = applied and derotate
    depth = resample_depth(small, q.T if derotated else np.eye(3), image.shape[:2])
    timings["derotate"] = (time.perf_counter() - start) * 1000.0
    return PipelineResult(
        vector=v,
        tilt_deg=tilt,
        applied=applied,
        derotated=derotated,
        upright=result,
        aligned_image=aligned,
        model_depth=small,
        depth=depth,
        timings_ms=timings,
    )
