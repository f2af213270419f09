"""f_u(I): the up vector of a panorama, the CNN's estimate sharpened by vanishing points.

The policy that combines the CNN (``service.inference.upright``) with the line geometry
(``service.geometry.vanishing``): where the lines search, which answer wins, when the CNN is
asked to check a vertical, and the room frame search when the CNN is far off or upside down.
"""

from __future__ import annotations

import dataclasses
import math
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np

from service.geometry import resample, sphere
from service.geometry.vanishing import (
    MIN_MANHATTAN_DEG,
    LineSegments,
    Refinement,
    detect_segments,
    refine_upright,
    room_axes,
)
from service.inference.upright import UprightEstimate, UprightEstimator, agreement_confidence
from service.io import pixels

WIDE_GATE_DEG = 45.0  # the search radius of ``refine_estimate`` when the usual gate finds nothing
CHECKED_CORRECTION_DEG = 20.0  # larger corrections of the CNN's vector are checked by the CNN
UPRIGHT_CHECK_DEG = 45.0  # ... which must see the aligned image nearer upright than horizontal
FRAME_MARGIN_DEG = 15.0  # frame_search: the CNN's choice of axis must be this much clearer


@dataclass(frozen=True)
class UprightResult:
    """The learned estimate, its optional line-based refinement, and the vector to use.

    ``estimate``: the CNN's estimate behind ``vector``: the exact views' one that the lines
    refined, or else the horizon views' one (``estimate_upright``). ``confidence``: the
    model's alone when nothing refined the vector (None without augmentation), else both
    sources (``combined_confidence``). ``timings_ms``: ``upright`` (the CNN's passes) and
    ``refine`` (the refinement after the line detection), milliseconds.
    """

    vector: np.ndarray
    estimate: UprightEstimate
    refinement: Refinement | None
    confidence: float | None
    timings_ms: dict[str, float] = field(default_factory=dict)


def combined_confidence(model: float | None, lines: float, correction_deg: float) -> float:
    """1 - (1 - model * a)(1 - lines): the line evidence's confidence, raised by the CNN's as
    far as the CNN's vector agrees with the refined one, a = ``agreement_confidence`` of the
    correction (0.5 at 5 degrees; a CNN far off backs nothing). ``model`` None counts as 0."""
    backing = 0.0 if model is None else model * agreement_confidence(correction_deg)
    return 1.0 - (1.0 - backing) * (1.0 - lines)


def seen_tilt_deg(model: UprightEstimator, model_input: np.ndarray, v: np.ndarray) -> float:
    """The tilt, degrees, that the CNN sees in the panorama aligned with ``v``: one view of
    ``model_input`` (the image at the model's input size) rotated by Q(v)."""
    aligned = resample.rotate(model_input, sphere.align_rotation(v))
    return sphere.tilt_deg(model.estimate(aligned, augment=False).vector)


def frame_search(
    image: np.ndarray, v0: np.ndarray, model: UprightEstimator, segments: LineSegments
) -> Refinement | None:
    """The up vector among the six signed axes of the panorama's room frame, chosen by the CNN.

    For a CNN that is far off or upside down (a camera mounted overhead, say): the strongest
    vanishing point anywhere with Manhattan evidence (``refine_upright`` with a 90-degree gate,
    at least ``MIN_MANHATTAN_DEG`` degrees of segments through the horizontal axes of its
    frame) gives the frame's three axes (``room_axes``); the panorama is aligned with each of
    the six signed axes and shown to the CNN (one view each). The axis it sees under
    ``UPRIGHT_CHECK_DEG`` from upright, with every other axis at least ``FRAME_MARGIN_DEG``
    further, wins and is polished by ``refine_upright`` around it (kept as found if that
    refuses). None without such a frame or without a clear winner. ``image``: the panorama
    at any size (``model.model_input`` of it is shown to the CNN; pass that to resize once).
    """
    found = refine_upright(
        None,
        v0,
        max_deviation_deg=90.0,
        min_support_share=math.inf,  # a room frame only
        min_converging_lines=math.inf,
        segments=segments,
    )
    axes = room_axes(segments, found.vector) if found.manhattan_deg >= MIN_MANHATTAN_DEG else None
    if math.isnan(found.correction_deg) or axes is None:
        return None
    small = model.model_input(image)
    signed = [sign * axis for axis in axes for sign in (1.0, -1.0)]
    seen = sorted((seen_tilt_deg(model, small, axis), i) for i, axis in enumerate(signed))
    (best_tilt, best), (next_tilt, _) = seen[0], seen[1]
    if best_tilt >= UPRIGHT_CHECK_DEG or next_tilt - best_tilt < FRAME_MARGIN_DEG:
        return None
    polished = refine_upright(None, signed[best], segments=segments)
    return dataclasses.replace(
        polished,
        refined=True,
        correction_deg=float(sphere.angular_error_deg(polished.vector, v0)),
        reason=f"room frame: the CNN sees the image aligned with this axis {best_tilt:.0f} "
        f"degrees tilted, with the next axis {next_tilt:.0f} degrees"
        + ("" if polished.refined else " (kept as found: " + polished.reason + ")"),
    )


def refine_estimate(
    image: np.ndarray,
    v0: np.ndarray,
    model: UprightEstimator,
    segments: LineSegments,
    model_input: np.ndarray | None = None,
) -> Refinement:
    """The CNN's vector ``v0`` sharpened by the vertical vanishing point of ``segments``.

    First ``refine_upright`` with its usual gate (30 degrees). When that keeps v0, the CNN
    may be further off than the gate: the vertical is searched within ``WIDE_GATE_DEG`` of
    v0, and accepted only with the line evidence of ``refine_upright`` and strong Manhattan
    support (``refine.manhattan_axes``: a room frame, not a chance intersection; converging
    lines alone do not pass there). Every vertical found is shown to the CNN: on the panorama
    aligned with it (``seen_tilt_deg``) the CNN must see a tilt under ``UPRIGHT_CHECK_DEG``,
    nearer upright than lying on its side. A vertical more than ``CHECKED_CORRECTION_DEG``
    from v0 that fails this is refused (so far from v0 a frame axis can be a horizontal one).
    When nothing was found, or the CNN sees the vertical found on its side, ``frame_search``
    lets the CNN choose among the axes of the room frame; failing that, the vertical found
    within ``CHECKED_CORRECTION_DEG`` stays, and otherwise v0 is kept.
    ``Refinement.reason`` says which of these answered. ``model_input``: ``image`` at the
    model's input size, if the caller has it already (the CNN's checks use it).
    """
    small = model.model_input(image) if model_input is None else model_input
    candidate = refine_upright(image, v0, segments=segments)
    if not candidate.refined:
        wide = refine_upright(
            image,
            v0,
            max_deviation_deg=WIDE_GATE_DEG,
            min_support_share=math.inf,  # only Manhattan evidence passes
            min_converging_lines=math.inf,
            segments=segments,
        )
        if wide.refined:
            candidate = wide
    seen = math.nan
    if candidate.refined:
        seen = seen_tilt_deg(model, small, candidate.vector)
        if seen < UPRIGHT_CHECK_DEG:
            if candidate.correction_deg <= CHECKED_CORRECTION_DEG:
                return candidate
            return dataclasses.replace(
                candidate,
                reason=f"refined {candidate.correction_deg:.0f} degrees from the CNN's vector; "
                f"the CNN sees the result {seen:.0f} degrees tilted",
            )
    frame = frame_search(small, v0, model, segments)
    if frame is not None:
        return frame
    if not candidate.refined:
        return candidate
    if candidate.correction_deg <= CHECKED_CORRECTION_DEG:
        return dataclasses.replace(
            candidate,
            reason=f"refined; the CNN sees the result {seen:.0f} degrees tilted, and no room "
            "frame offers an axis it sees upright",
        )
    return dataclasses.replace(
        candidate,
        vector=sphere.as_unit_vector(v0),
        refined=False,
        reason=f"a vertical {candidate.correction_deg:.0f} degrees from the CNN's vector, but "
        f"the CNN sees the image aligned with it {seen:.0f} degrees from upright",
    )


def estimate_upright(
    image: np.ndarray,
    model: UprightEstimator,
    augment: bool = True,
    refine: bool = True,
    model_input: np.ndarray | None = None,
    line_pool: Executor | None = None,
) -> UprightResult:
    """f_u(I): the CNN's up vector (with TTA), sharpened by vanishing points when ``refine``.

    The lines search around the CNN's estimate from the exact views (column shifts and
    mirrors): less accurate on average than the horizon views, but less often far off, and
    the search needs its vertical within its gate. When they refine nothing, the answer is
    the horizon views' estimate (without ``refine`` too); ``estimate.inference_ms`` then
    counts both. The line segments do not depend on the CNN's answer: with a ``line_pool``
    they are detected on one of its threads while the CNN runs. ``model_input``: ``image``
    at the model's input size, if the caller has it already.
    """
    if model_input is None:
        model_input = model.model_input(image)  # resized once, for the CNN's estimates and checks
    if not refine:
        estimate = model.estimate(model_input, augment=augment)
        timings = {"upright": estimate.inference_ms, "refine": 0.0}
        return UprightResult(estimate.vector, estimate, None, estimate.confidence, timings)
    rgb = pixels.to_rgb8(image)
    found = line_pool.submit(detect_segments, rgb) if line_pool else None
    prior = model.estimate(model_input, augment=augment, exact_views=True)
    segments = found.result() if found else detect_segments(rgb)
    start = time.perf_counter()
    refinement = refine_estimate(rgb, prior.vector, model, segments, model_input)
    timings = {"upright": prior.inference_ms, "refine": (time.perf_counter() - start) * 1000.0}
    if not refinement.refined:
        answer = prior
        if augment:  # the horizon views answer; the time counts both view sets
            horizon = model.estimate(model_input)
            timings["upright"] += horizon.inference_ms
            answer = dataclasses.replace(horizon, inference_ms=timings["upright"])
        return UprightResult(answer.vector, answer, refinement, answer.confidence, timings)
    confidence = combined_confidence(
        prior.confidence, refinement.confidence, refinement.correction_deg
    )
    return UprightResult(refinement.vector, prior, refinement, confidence, timings)
