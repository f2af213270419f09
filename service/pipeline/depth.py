"""The rotation-aware depth pipeline (paper Eq. 2): D = R^-1(f_d(R(I, f_u(I))), f_u(I)).

decode -> upright estimate (or the caller's vector) -> align -> depth -> de-rotate.
With the hybrid rule, nothing is rotated when the tilt is below ``threshold_deg`` (psi), nor
when the estimate abstained (``UprightResult.abstained``: the panorama is left as it is).
With a camera height, a relative depth is scaled to metres from the floor found below the
camera in the gravity-aligned frame (``pipeline.metric``), once, on the model's output.
The input is rotated at its own resolution; the depth comes back at the input's resolution,
de-rotated with the core's depth-safe resampling in a single resampling step. A partial
panorama's depth is 0 wherever its ``valid`` mask says nothing was captured.
"""

from __future__ import annotations

import time
from concurrent.futures import Executor
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from service.geometry import resample, sphere
from service.inference.depth import resample_depth
from service.io import pixels
from service.pipeline.metric import MetricScale, floor_scale
from service.pipeline.panorama_depth import DepthModel
from service.pipeline.upright import UprightResult
from service.pipeline.view_alignment import ViewAlignment

DEFAULT_THRESHOLD_DEG = 14.0
"""psi, degrees: below this tilt the panorama is not rotated (the paper's hybrid rule)."""


@dataclass
class PipelineResult:
    """Everything the pipeline computed.

    ``vector``: up vector of the input (unit); ``applied``: whether the image was rotated,
    ``applied_reason`` why or why not;
    ``aligned_image``: the gravity-aligned input (the input itself when not applied);
    ``model_depth``: the depth model's output for it (model size); ``aligned_depth``:
    depth of the aligned image at the input's size; ``depth``: depth aligned with the input
    (de-rotated), or the aligned depth when ``derotate`` is off; ``depth_metric``: whether the
    depth values are metres (scaled from the floor, or the depth manifest's ``metric``) or
    relative; ``scale``: how (``metric.MetricScale``); ``source``: where ``vector`` came from
    (``request``, ``metadata`` or ``image``, ``pipeline.photo_sphere``); ``depth_model``: the
    name of the depth model; ``alignment``: how its views were made one depth
    (``view_alignment.ViewAlignment``; None for one equirectangular forward).
    """

    vector: np.ndarray
    tilt_deg: float
    applied: bool
    applied_reason: str
    derotated: bool
    upright: UprightResult | None
    aligned_image: np.ndarray
    model_depth: np.ndarray
    depth: np.ndarray
    depth_metric: bool
    scale: MetricScale
    timings_ms: dict[str, float] = field(default_factory=dict)
    source: str = "image"
    depth_model: str = "depth"
    alignment: ViewAlignment | None = None

    @property
    def depth_in_aligned_frame(self) -> bool:
        """Whether ``depth`` is in the aligned frame (rotated and not de-rotated), not the
        input's."""
        return self.applied and not self.derotated

    @property
    def vector_trusted(self) -> bool:
        """Whether the up vector may orient outputs: given by the caller, or an estimate that
        did not abstain."""
        return self.upright is None or not self.upright.abstained

    @property
    def output_vector(self) -> np.ndarray | None:
        """The up vector of ``aligned_image``: +z when rotated, the input's when left as it
        is with a trusted vector, None where the estimate abstained (unknown)."""
        if self.applied:
            return sphere.UP.copy()
        return self.vector if self.vector_trusted else None

    @cached_property
    def aligned_depth(self) -> np.ndarray:
        """Depth of the aligned image at the input's size (computed on first use)."""
        if not self.derotated:
            return self.depth
        return resample_depth(self.model_depth, np.eye(3), self.depth.shape)


def run_pipeline(
    image: np.ndarray,
    v: np.ndarray,
    depth_model: DepthModel,
    threshold_deg: float = DEFAULT_THRESHOLD_DEG,
    derotate: bool = True,
    upright: UprightResult | None = None,
    threads: int = 1,
    pool: Executor | None = None,
    camera_height_m: float | None = None,
    source: str = "image",
    valid: np.ndarray | None = None,
    depth_name: str = "depth",
) -> PipelineResult:
    """Align an H x 2H panorama with its up vector ``v``, estimate depth, and de-rotate it.

    ``upright``: the estimate behind ``v`` (None for a caller's vector), carried into the
    result with its timings. ``threads``: for the full-size resampling (``resample.rotate``);
    ``pool``: for the depth model's views (``DepthEstimator.predict_model_size``).
    ``camera_height_m``: the camera's height above the floor, metres, for the metric scale
    (None: the depth stays as the model gives it). ``source``: where ``v`` came from;
    ``valid``: the captured pixels of a partial panorama (None: all), the depth 0 elsewhere;
    ``depth_name``: the depth model's name, for the result. A model that needs gravity (an
    affine one's floor) is told the world's up where the panorama is left as it is.
    """
    timings = dict(upright.timings_ms) if upright else {}
    v = sphere.as_unit_vector(v)
    tilt = sphere.tilt_deg(v)
    applied = tilt >= threshold_deg
    if tilt < threshold_deg:
        reason = f"tilt {tilt:.2f} deg below threshold_deg {threshold_deg:g}: left as it is"
    elif upright is not None and upright.abstained:
        applied = False
        reason = f"abstained ({upright.abstain_reason}): left as it is"
    else:
        reason = f"tilt {tilt:.2f} deg at or above threshold_deg {threshold_deg:g}: rotated"
    q = sphere.align_rotation(v) if applied else np.eye(3)

    start = time.perf_counter()
    aligned = resample.rotate(image, q, threads=threads) if applied else image
    timings["align"] = (time.perf_counter() - start) * 1000.0
    prediction = depth_model.predict_model_size(aligned, pool, None if applied else v)
    small = prediction.depth
    timings["depth"] = prediction.inference_ms
    if valid is not None:  # the model's depth is in the aligned frame
        small = small * valid_mask(valid, q, small.shape, threads)

    start = time.perf_counter()
    if camera_height_m is None:
        scale = MetricScale(
            1.0 if depth_model.metric else None,
            "model" if depth_model.metric else "none",
            reason=None if depth_model.metric else "no metric scale asked for",
        )
    else:  # the model's depth is in the aligned frame when applied, else in the input's
        to_gravity = np.eye(3) if applied else sphere.align_rotation(v)
        scale = floor_scale(
            small, to_gravity, camera_height_m, depth_model.metric, prediction.image
        )
    if scale.source == "floor":
        small = small * np.float32(scale.scale)
    timings["scale"] = (time.perf_counter() - start) * 1000.0

    start = time.perf_counter()
    # D(d) = D_aligned(Q d) = rotate(D_aligned, Q^T): one depth-safe resampling from model size
    derotated = applied and derotate
    depth = resample_depth(small, q.T if derotated else np.eye(3), image.shape[:2], threads)
    if valid is not None:
        in_input_frame = derotated or not applied
        depth = depth * (valid if in_input_frame else valid_mask(valid, q, depth.shape, threads))
    timings["derotate"] = (time.perf_counter() - start) * 1000.0
    return PipelineResult(
        vector=v,
        tilt_deg=tilt,
        applied=applied,
        applied_reason=reason,
        derotated=derotated,
        upright=upright,
        aligned_image=aligned,
        model_depth=small,
        depth=depth,
        depth_metric=scale.metric,
        scale=scale,
        timings_ms=timings,
        source=source,
        depth_model=depth_name,
        alignment=prediction.alignment,
    )


def valid_mask(
    valid: np.ndarray, rotation: np.ndarray, shape: tuple[int, ...], threads: int = 1
) -> np.ndarray:
    """A partial panorama's ``valid`` mask (H, 2H, bool) rotated by ``rotation`` (as
    ``resample.rotate``) and resized to ``shape``: True where at least half captured."""
    mask = valid.astype(np.float32)
    if not np.allclose(rotation, np.eye(3)):
        mask = resample.rotate(mask, rotation, threads=threads)
    return pixels.resize_image(mask, tuple(shape[:2])) > 0.5
