"""f_u(I): the up vector of a panorama, the CNN's estimate sharpened by vanishing points, its
axis and sign decided by AxisUp.

The policy that combines three sources: VectorUp (``service.inference.upright``) gives a coarse
vector; the line geometry (``service.geometry.vanishing``) pins a vertical or a whole room frame
down to a fraction of a degree, but cannot tell which of a frame's six signed axes is up;
AxisUp (``service.inference.axis``), shown the panorama aligned with the frame (or with the one
vertical found, or with the CNN's vector where no lines are), decides that. So the lines find
the frame, and a model trained for exactly that decision picks its axis and sign.

1. The CNN's single view gives the prior v0; the lines search within 30 degrees of it, then
   within ``WIDE_GATE_DEG`` with Manhattan evidence only; failing both, the strongest room
   frame anywhere (Manhattan evidence, any direction). Where that finds nothing, the CNN's
   exact views (column shifts, mirrors), less often far off, give v0 for a second search; on
   a partial panorama's canvas, which the CNN sees mostly black, the prior's centre gives v0
   for a third (not under the uniform prior).
2. A vertical or frame found: AxisUp decides among its signed axes (``choose_axis``); an axis
   other than the vertical found is polished by the lines around it.
3. No lines: the CNN's horizon views answer, and AxisUp checks their sign; where it sees the
   answer on its side, the horizon views start again from the axis it picks. A weak vertical
   near that answer (the poles, trunks and edges of a scene with no room frame, found with
   relaxed thresholds) sharpens it, or failing that, segments on one great circle all around
   its horizon (a sea's or plain's far horizon: ``horizon_lines``); ``LineFreeSharpening``
   says how. The answer is still weighed as a line-free one (its posterior, abstention and
   confidence), since such a vertical may be a slanted structure's and such a circle an edge
   above or below the camera.

``flipped_suspect`` is set where AxisUp's choice has probability under ``SURE_PROBABILITY`` or
the CNN's views disagree about up and down.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace

import numpy as np

from service.geometry import resample, sphere
from service.geometry.vanishing import (
    MIN_MANHATTAN_DEG,
    LineSegments,
    Refinement,
    detect_segments,
    horizon_lines,
    line_image,
    refine_upright,
    room_axes,
    segments_within,
)
from service.inference.axis import (
    AXES,
    DOWN_AXIS,
    UP_AXIS,
    AxisClassifier,
    AxisDecision,
    AxisViews,
)
from service.inference.calibration import ConfidenceCalibration
from service.inference.upright import UprightEstimate, UprightEstimator, agreement_confidence
from service.io import pixels
from service.pipeline.orientation import PRIORS, OrientationPrior

WIDE_GATE_DEG = 45.0  # the search radius of ``find_vertical`` when the usual gate finds nothing
SURE_PROBABILITY = 0.9  # AxisUp's choice below this probability is flagged (flipped_suspect)
AXIS_VIEWS = AxisViews(8, 1, 0.98)  # one view, all 8 unless it is sure (bench.tune_axis)
# the line detection's ten views in two parts of about equal cost, one per helper thread
LINE_VIEW_PARTS = (slice(0, 4), slice(4, 10))


@dataclass(frozen=True)
class LineFreeSharpening:
    """How ``sharpen_line_free`` looks for a line-free answer's weak vertical (``thresholds``
    of ``refine_upright``, relaxed, within ``gate_deg``) and its horizon lines
    (``horizon_lines`` within ``horizon_gate_deg``, None for none, accepted with at least
    ``horizon_min_length_deg`` over ``horizon_min_sectors`` of 8 sectors). The defaults were
    chosen on the training split's two folds (``bench.sharpen_line_free``, docs/results.md)."""

    thresholds: dict[str, float] = field(
        default_factory=lambda: {
            "min_inliers": 8,
            "min_inlier_length_deg": 30.0,
            "min_sectors": 2,
            "min_lines": 5,
            "min_support_share": 0.25,
            "min_converging_lines": 12,
        }
    )
    gate_deg: float = 20.0
    horizon_gate_deg: float | None = 15.0
    horizon_min_length_deg: float = 40.0
    horizon_min_sectors: int = 5


SHARPENING = LineFreeSharpening()


@dataclass(frozen=True)
class UprightResult:
    """The learned estimate, its optional line-based refinement, the axis decision, and the
    vector to use.

    ``orientation``: the name of the prior that weighed AxisUp's decision (None without
    refinement, where no decision is made); ``abstained``: the prior's posterior of the answer
    was too low to act on (``OrientationPrior.abstains``), ``abstain_reason`` says why.
    ``estimate``: the CNN's estimate behind ``vector``: the one the lines refined (the single
    view's, or the exact views' where the first search found nothing), or else the horizon
    views' one. ``axis``: AxisUp's decision on the frame (None
    without refinement). ``confidence`` in [0, 1]: ``combined_confidence`` (None without
    augmentation and refinement). ``timings_ms``: ``upright`` (the CNN's and AxisUp's
    passes) and ``refine`` (the line search after the detection), milliseconds.
    """

    vector: np.ndarray
    estimate: UprightEstimate
    refinement: Refinement | None
    confidence: float | None
    flipped_suspect: bool = False
    axis: AxisDecision | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    orientation: str | None = None
    abstained: bool = False
    abstain_reason: str | None = None

    @property
    def kind(self) -> str | None:
        """The kind of answer whose calibration table weighs it (``answer_kind``); None
        without refinement."""
        return None if self.axis is None else answer_kind(self.refinement)


def answer_kind(refinement: Refinement | None) -> str:
    """The kind of an answer of the lines' search (``calibration.KINDS``): ``refined`` where
    the lines found the frame, else ``line_free``, sharpened (``sharpen_line_free``) or not."""
    found = refinement is not None and refinement.refined and not refinement.weak
    return "refined" if found else "line_free"


def combined_confidence(model: float | None, lines: float, correction_deg: float) -> float:
    """1 - (1 - model * a)(1 - lines): the line evidence's confidence, raised by the CNN's as
    far as the CNN's vector agrees with the refined one, a = ``agreement_confidence`` of the
    correction (0.5 at 5 degrees; a CNN far off backs nothing). ``model`` None counts as 0."""
    backing = 0.0 if model is None else model * agreement_confidence(correction_deg)
    return 1.0 - (1.0 - backing) * (1.0 - lines)


def calibrated(
    calibration: ConfidenceCalibration | None, kind: str, raw: float | None, orientation: str
) -> float | None:
    """``raw`` through the calibration table of ``kind`` under the ``orientation`` prior, or
    as it is without one."""
    return raw if calibration is None else calibration.apply(kind, raw, orientation)


def frame_rotation(axes: list[np.ndarray]) -> np.ndarray:
    """The rotation R that takes a frame's axes to +x, +y, +z (``axes``: [v, h1, h2] from
    ``room_axes``, mapped to z, x, y; or [v] alone, mapped to z by Q(v))."""
    if len(axes) == 1:
        return sphere.align_rotation(axes[0])
    v, h1, h2 = (sphere.as_unit_vector(a) for a in axes)
    if np.dot(np.cross(h1, h2), v) < 0:
        h2 = -h2
    return np.stack([h1, h2, v])


def choose_axis(
    axis_input: np.ndarray,
    axes: list[np.ndarray],
    axis_model: AxisClassifier,
    views: AxisViews = AXIS_VIEWS,
    pool: Executor | None = None,
    prior: OrientationPrior = PRIORS["any"],
) -> tuple[np.ndarray, AxisDecision]:
    """The signed frame axis most likely up, as a unit vector in the input's frame, and the
    decision: AxisUp's probabilities over ``views`` test-time views weighed by the ``prior``
    at each axis's direction (``OrientationPrior.posterior``). ``axis_input``: the panorama
    at AxisUp's input size; ``pool``: for the views' batch (``AxisClassifier.decide``)."""
    rotation = frame_rotation(axes)
    decision = axis_model.decide(resample.rotate(axis_input, rotation), views, pool)
    posterior = prior.posterior(AXES @ rotation, decision.probabilities)
    chosen = int(np.argmax(posterior))
    decision = replace(
        decision, probabilities=posterior, axis=chosen, probability=float(posterior[chosen])
    )
    return rotation.T @ decision.direction, decision


def find_vertical(v0: np.ndarray, segments: LineSegments) -> tuple[Refinement, bool]:
    """The vertical vanishing point near the CNN's ``v0``: within 30 degrees, else within
    ``WIDE_GATE_DEG`` with Manhattan evidence only, else the strongest room frame anywhere
    (``refined`` False, for ``choose_axis`` to judge). Returns it and whether one was found;
    without one, the 30-degree search's refusal (its ``reason`` says why)."""
    candidate = refine_upright(None, v0, segments=segments)
    if candidate.refined:
        return candidate, True
    frame_only = {"min_support_share": math.inf, "min_converging_lines": math.inf}
    wide = refine_upright(
        None, v0, max_deviation_deg=WIDE_GATE_DEG, segments=segments, **frame_only
    )
    if wide.refined:
        return wide, True
    anywhere = refine_upright(None, v0, max_deviation_deg=90.0, segments=segments, **frame_only)
    if anywhere.manhattan_deg >= MIN_MANHATTAN_DEG and not math.isnan(anywhere.correction_deg):
        return replace(anywhere, reason="room frame far from the CNN's vector"), True
    return candidate, False


def sharpen_line_free(
    vector: np.ndarray, segments: LineSegments, how: LineFreeSharpening = SHARPENING
) -> Refinement | None:
    """The weak vertical near a line-free answer ``vector``, or else the normal of the
    horizon lines around it (``how``), as a ``Refinement`` (``weak`` True) whose reason says
    which; None where neither is found."""
    weak = refine_upright(
        None, vector, max_deviation_deg=how.gate_deg, segments=segments, **how.thresholds
    )
    if weak.refined:
        reason = (
            f"no room frame or clear vertical; a weak vertical ({weak.inliers} segments on "
            f"{weak.lines} lines) {weak.correction_deg:.1f} degrees from the CNN's answer "
            "sharpens it, weighed as a line-free answer"
        )
        return replace(weak, reason=reason, weak=True)
    if how.horizon_gate_deg is None:
        return None
    horizon = horizon_lines(segments, vector, how.horizon_gate_deg)
    if (
        horizon is None
        or horizon.length_deg < how.horizon_min_length_deg
        or horizon.sectors < how.horizon_min_sectors
    ):
        return None
    correction = float(sphere.angular_error_deg(horizon.vector, vector))
    reason = (
        f"no vertical; {horizon.segments} segments on one great circle around the horizon "
        f"({horizon.length_deg:.0f} degrees over {horizon.sectors} of 8 sectors), "
        f"{correction:.1f} degrees from the CNN's answer, give its normal, weighed as a "
        "line-free answer"
    )
    return Refinement(
        vector=horizon.vector,
        refined=True,
        inliers=horizon.segments,
        azimuth_coverage=horizon.sectors,
        residual_deg=math.nan,
        reason=reason,
        confidence=0.0,
        correction_deg=correction,
        weak=True,
    )


def refine_estimate(
    v0: np.ndarray,
    segments: LineSegments,
    axis_model: AxisClassifier,
    axis_input: np.ndarray,
    axis_views: AxisViews = AXIS_VIEWS,
    pool: Executor | None = None,
    prior: OrientationPrior = PRIORS["any"],
) -> tuple[Refinement, AxisDecision | None]:
    """The CNN's vector ``v0`` made exact by the lines, its axis and sign chosen by AxisUp.

    A vertical found (``find_vertical``) and, with Manhattan evidence, its room frame
    (``room_axes``) are shown to AxisUp aligned (``choose_axis``, weighed by the ``prior``).
    Its choice is the answer,
    polished by the lines around it when it is another axis than the vertical found (kept as
    chosen if they refuse). Without any vertical, the refinement is not ``refined`` and the
    decision None.
    """
    found, usable = find_vertical(v0, segments)
    if not usable:
        return found, None
    vertical = found.vector
    axes = room_axes(segments, vertical) if found.manhattan_deg >= MIN_MANHATTAN_DEG else None
    up, decision = choose_axis(axis_input, axes or [vertical], axis_model, axis_views, pool, prior)
    said = f"AxisUp: posterior {decision.probability:.2f}"
    if sphere.angular_error_deg(up, vertical) < 1.0 and found.refined:
        return replace(found, reason=f"{found.reason}; {said}"), decision
    polished = refine_upright(None, up, segments=segments)
    how = "room frame" if axes else "the vertical found"
    if polished.refined:
        reason = f"{how}: AxisUp picks this axis ({said}); refined"
        vector = polished.vector
    else:  # AxisUp's axis, as the frame gave it
        reason = f"{how}: AxisUp picks this axis ({said}); kept as found: {polished.reason}"
        vector = up
    result = replace(
        polished,
        vector=vector,
        refined=True,
        correction_deg=float(sphere.angular_error_deg(vector, v0)),
        reason=reason,
    )
    return result, decision


def estimate_upright(
    image: np.ndarray,
    model: UprightEstimator,
    axis_model: AxisClassifier | None = None,
    augment: bool = True,
    refine: bool = True,
    model_input: np.ndarray | None = None,
    pool: Executor | None = None,
    calibration: ConfidenceCalibration | None = None,
    axis_views: AxisViews = AXIS_VIEWS,
    orientation: OrientationPrior = PRIORS["any"],
    valid: np.ndarray | None = None,
) -> UprightResult:
    """f_u(I): the CNN's up vector (with TTA); with ``refine``, sharpened by vanishing points
    and its axis and sign decided by AxisUp (``axis_model``, needed then) weighed by the
    ``orientation`` prior, which may abstain. ``calibration`` maps the raw confidence of a
    refined or line-free answer to its calibrated value (the raw score without it);
    ``axis_views``: AxisUp's test-time views.

    The lines search around the CNN's single view, and again around its exact views (with
    ``augment``) where they find nothing there. Where neither finds a vertical, the horizon
    views answer, AxisUp checks them and a weak vertical or horizon lines near them sharpen them
    (``sharpen_line_free``). The line segments do not depend on the CNN's answer: with a
    ``pool`` (two threads) they are detected on its threads
    (``LINE_VIEW_PARTS``) while the CNN runs, and the CNN's and AxisUp's batches of views run
    in two halves at once, the second on one of them.
    ``model_input``: ``image`` at the model's input size, if the caller has it already (AxisUp
    shares it when its size is the same). ``valid``: a partial panorama's captured pixels
    (None: all); the lines count only inside them (``segments_within``), and are searched
    around the prior's centre too where the CNN's views find nothing.
    """
    if not refine:
        if model_input is None:
            model_input = model.model_input(image)
        estimate = model.estimate(model_input, augment=augment, pool=pool)
        timings = {"upright": estimate.inference_ms, "refine": 0.0}
        return UprightResult(
            estimate.vector,
            estimate,
            None,
            estimate.confidence,
            estimate.flipped_suspect,
            timings_ms=timings,
        )
    if axis_model is None:
        raise ValueError("the refinement needs an AxisUp model")
    rgb = pixels.to_rgb8(image)
    grey = line_image(rgb)  # made once for both parts
    found = None
    if pool is not None:
        found = [pool.submit(detect_segments, grey, views=part) for part in LINE_VIEW_PARTS]
    if model_input is None:
        model_input = model.model_input(rgb)  # resized once, for every model pass
    single = model.estimate(model_input, augment=False)
    axis_input = (
        model_input if axis_model.input_hw == model.input_hw else axis_model.model_input(rgb)
    )
    segments = (
        LineSegments.concatenate([part.result() for part in found])
        if found
        else detect_segments(grey)
    )
    if valid is not None:
        segments = segments_within(segments, valid)
    upright_ms, refine_ms = 0.0, 0.0
    for exact in (False, True) if augment else (False,):
        # the single view first; the exact views, less often far off, only if it found nothing
        prior = model.estimate(model_input, exact_views=True, pool=pool) if exact else single
        upright_ms += prior.inference_ms
        start = time.perf_counter()
        refinement, decision = refine_estimate(
            prior.vector, segments, axis_model, axis_input, axis_views, pool, orientation
        )
        refine_ms += (time.perf_counter() - start) * 1000.0
        if refinement.refined:
            break
    if not refinement.refined and valid is not None and not orientation.uniform:
        # a partial canvas, mostly black to the CNN: the lines searched around the prior too
        start = time.perf_counter()
        refinement, decision = refine_estimate(
            np.asarray(orientation.centre),
            segments,
            axis_model,
            axis_input,
            axis_views,
            pool,
            orientation,
        )
        refine_ms += (time.perf_counter() - start) * 1000.0
    if refinement.refined:
        raw = combined_confidence(
            prior.confidence, refinement.confidence, refinement.correction_deg
        )
        confidence = calibrated(
            calibration, answer_kind(refinement), raw * decision.probability, orientation.name
        )
        abstained = orientation.abstains(decision.probability, refinement.vector)
        suspect = decision.probability < SURE_PROBABILITY or abstained
        return UprightResult(
            refinement.vector,
            prior,
            refinement,
            confidence,
            suspect,
            decision,
            {"upright": upright_ms + decision.inference_ms, "refine": refine_ms},
            orientation.name,
            abstained,
            abstain_reason(orientation, abstained, decision.probability, "the lines' frame"),
        )
    answer = prior
    if augment:
        answer = model.estimate(model_input, first=single.vector, pool=pool)
        upright_ms += answer.inference_ms
    up, decision = choose_axis(
        axis_input, [answer.vector], axis_model, axis_views, pool, orientation
    )
    upright_ms += decision.inference_ms
    vector = answer.vector
    if decision.axis == DOWN_AXIS:  # AxisUp sees the CNN's answer upside down
        vector = -answer.vector
    elif decision.axis != UP_AXIS and augment:  # on its side: horizon views from its axis
        answer = model.estimate(model_input, first=up, pool=pool)
        upright_ms += answer.inference_ms
        vector = answer.vector
    start = time.perf_counter()
    sharpened = sharpen_line_free(vector, segments)
    if sharpened is not None:
        vector, refinement = sharpened.vector, sharpened
    refine_ms += (time.perf_counter() - start) * 1000.0
    posterior = orientation.line_free_posterior(decision.probability, vector)
    raw = None if answer.confidence is None else answer.confidence * posterior
    confidence = calibrated(calibration, answer_kind(refinement), raw, orientation.name)
    abstained = orientation.abstains(posterior, vector)
    suspect = answer.flipped_suspect or decision.probability < SURE_PROBABILITY or abstained
    return UprightResult(
        vector,
        answer,
        refinement,
        confidence,
        suspect,
        decision,
        {"upright": upright_ms, "refine": refine_ms},
        orientation.name,
        abstained,
        abstain_reason(orientation, abstained, posterior, "no lines: the CNN's vector alone"),
    )


def abstain_reason(
    orientation: OrientationPrior, abstained: bool, posterior: float, evidence: str
) -> str | None:
    """Why an answer of this ``posterior`` abstained (on what ``evidence``), or None."""
    if not abstained:
        return None
    return (
        f"{evidence}; the {orientation.name} prior's posterior of the answer is "
        f"{posterior:.2f}, under {orientation.abstain_below:.2f}"
    )
