"""f_u(I): the up vector of a panorama, the CNN's estimate sharpened by vanishing points, its
axis and sign decided by AxisUp.

The policy that combines three sources: VectorUp (``service.inference.upright``) gives a coarse
vector; the line geometry (``service.geometry.vanishing``) pins a vertical or a whole room frame
down to a fraction of a degree, but cannot tell which of a frame's six signed axes is up;
AxisUp (``service.inference.axis``), shown the panorama aligned with the frame (or with the one
vertical found, or with the CNN's vector where no lines are), decides that, with a second
opinion: the views (``service.inference.views``), the frame's cube faces at a resolution where
objects are recognisable, judged each for where up lies in it. So the lines find the frame,
and two models trained for exactly that decision pick its axis and sign, their evidence
multiplied under the orientation prior (``OrientationPrior.posterior``).

1. The CNN's single view gives the prior v0; the lines search within 30 degrees of it, then
   within ``WIDE_GATE_DEG`` with Manhattan evidence only; failing both, the strongest room
   frame anywhere (Manhattan evidence, any direction). Where that finds nothing, the CNN's
   exact views (column shifts, mirrors), less often far off, give v0 for a second search; on
   a partial panorama's canvas, which the CNN sees mostly black, the prior's centre gives v0
   for a third (not under the uniform prior).
2. A vertical or frame found: AxisUp and the views decide among its signed axes
   (``choose_axis``); an axis other than the vertical found is polished by the lines around it.
3. No lines: the CNN's horizon views answer, and AxisUp checks their sign; where it sees the
   answer on its side, the horizon views start again from the axis it picks. A weak vertical
   near that answer (the poles, trunks and edges of a scene with no room frame, found with
   relaxed thresholds) sharpens it, or failing that, segments on one great circle all around
   its horizon (a sea's or plain's far horizon: ``horizon_lines``); ``LineFreeSharpening``
   says how. The answer is still weighed as a line-free one (its posterior, abstention and
   confidence), since such a vertical may be a slanted structure's and such a circle an edge
   above or below the camera.

``flipped_suspect`` is set where the chosen axis has a posterior under ``SURE_PROBABILITY``,
the CNN's views disagree about up and down, or AxisUp and the views each choose another axis
(*disputed*): a disputed answer also has a calibration table of its own and, under a prior that
abstains, abstains when it lies 5 degrees or more from level.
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
from service.inference.views import (
    ALL_FACES,
    ViewEvidence,
    ViewJudge,
    first_faces,
    working_image,
)
from service.io import pixels
from service.pipeline.orientation import PRIORS, OrientationPrior, softmax

WIDE_GATE_DEG = 45.0  # the search radius of ``find_vertical`` when the usual gate finds nothing
SURE_PROBABILITY = 0.9  # AxisUp's choice below this probability is flagged (flipped_suspect)
AXIS_VIEWS = AxisViews(8, 1, 0.98)  # one view, all 8 unless it is sure (docs/results.md)
# the line detection's ten views in two parts of about equal cost, one per helper thread
LINE_VIEW_PARTS = (slice(0, 4), slice(4, 10))


@dataclass(frozen=True)
class LineFreeSharpening:
    """How ``sharpen_line_free`` looks for a line-free answer's weak vertical (``thresholds``
    of ``refine_upright``, relaxed, within ``gate_deg``) and its horizon lines
    (``horizon_lines`` within ``horizon_gate_deg``, None for none, accepted with at least
    ``horizon_min_length_deg`` over ``horizon_min_sectors`` of 8 sectors). The defaults were
    chosen on the training split's two folds (docs/results.md)."""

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
class SecondOpinion:
    """The views model and the panorama's ``working`` image (``views.working_image``) that
    its views are cut from."""

    judge: ViewJudge
    working: np.ndarray

    @classmethod
    def of(cls, judge: ViewJudge | None, image: np.ndarray) -> SecondOpinion | None:
        """The second opinion on ``image`` (RGB), or None without a views model."""
        return None if judge is None else cls(judge, working_image(image))

    def weighed(
        self, frame: np.ndarray, prior: OrientationPrior, axis_up: int, pool: Executor | None
    ) -> tuple[ViewEvidence, np.ndarray]:
        """The views' evidence on ``frame`` and its weighed log evidence b E for ``prior``
        (the manifest's power for ``any`` under a uniform prior, else for ``upright``): two
        side faces of AxisUp's axis ``axis_up`` first (``views.first_faces``), the other four
        too unless the first give that axis a posterior of the manifest's ``first_sure``."""
        power = self.judge.evidence_power["any" if prior.uniform else "upright"]
        first = first_faces(axis_up)
        evidence = self.judge.judge(self.working, frame, pool, first)
        sure = self.judge.first_sure
        if sure is None or softmax(power * evidence.log_evidence)[axis_up] < sure:
            rest = tuple(face for face in ALL_FACES if face not in first)
            evidence = evidence.merged(self.judge.judge(self.working, frame, pool, rest))
        return evidence, power * evidence.log_evidence


@dataclass(frozen=True)
class AxisChoice:
    """The frame axis chosen as up: ``probabilities``, the posterior over the frame's six
    signed axes (``AXES`` order, the frame's own); ``axis``, the chosen index, and
    ``probability``, its posterior; ``axis_up``, AxisUp's decision as it came, and ``views``,
    the views' evidence (None without a views model); ``inference_ms``, both models'
    passes."""

    probabilities: np.ndarray
    axis: int
    probability: float
    axis_up: AxisDecision
    views: ViewEvidence | None
    inference_ms: float

    @property
    def disputed(self) -> bool:
        """Whether AxisUp and the views each chose another axis (False without the views)."""
        return self.views is not None and self.views.axis != self.axis_up.axis

    @property
    def direction(self) -> np.ndarray:
        """The chosen signed axis as a unit vector in the frame."""
        return AXES[self.axis]


@dataclass(frozen=True)
class UprightResult:
    """The learned estimate, its optional line-based refinement, the axis decision, and the
    vector to use.

    ``orientation``: the name of the prior that weighed the axis decision (None without
    refinement, where no decision is made); ``abstained``: the prior's posterior of the answer
    was too low to act on, or its opinions disputed (``OrientationPrior.abstains``),
    ``abstain_reason`` says why.
    ``estimate``: the CNN's estimate behind ``vector``: the one the lines refined (the single
    view's, or the exact views' where the first search found nothing), or else the horizon
    views' one. ``axis``: the decision on the frame's axis (None without refinement);
    ``frame``: the frame it was made on, as a rotation taking its axes to x, y, z (None
    without refinement). ``confidence`` in [0, 1]: ``combined_confidence`` (None without
    augmentation and refinement). ``timings_ms``: ``upright`` (the CNN's and AxisUp's
    passes) and ``refine`` (the line search after the detection), milliseconds.
    """

    vector: np.ndarray
    estimate: UprightEstimate
    refinement: Refinement | None
    confidence: float | None
    flipped_suspect: bool = False
    axis: AxisChoice | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    orientation: str | None = None
    abstained: bool = False
    abstain_reason: str | None = None
    frame: np.ndarray | None = None

    @property
    def kind(self) -> str | None:
        """The kind of answer whose calibration table weighs it (``answer_kind``); None
        without refinement."""
        return None if self.axis is None else answer_kind(self.refinement, self.axis.disputed)

    def opinions(self) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The up vectors that AxisUp and the views (None without them) each chose alone, in
        the input's frame; None without a decision."""
        if self.axis is None or self.frame is None:
            return None
        axis_up = self.frame.T @ AXES[self.axis.axis_up.axis]
        views = None if self.axis.views is None else self.frame.T @ AXES[self.axis.views.axis]
        return axis_up, views


def answer_kind(refinement: Refinement | None, disputed: bool = False) -> str:
    """The kind of an answer (``calibration.KINDS``): ``disputed`` where AxisUp and the views
    chose other axes, else ``refined`` where the lines found the frame, else ``line_free``,
    sharpened (``sharpen_line_free``) or not."""
    if disputed:
        return "disputed"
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
    opinion: SecondOpinion | None = None,
) -> tuple[np.ndarray, AxisChoice, np.ndarray]:
    """The signed frame axis most likely up, as a unit vector in the input's frame, the
    choice and the frame (``frame_rotation``): AxisUp's probabilities over ``views``
    test-time views and the views' evidence (``opinion``, when given) weighed by the
    ``prior`` at each axis's direction (``OrientationPrior.posterior``). ``axis_input``: the
    panorama at AxisUp's input size; ``pool``: for the batches of views."""
    rotation = frame_rotation(axes)
    decision = axis_model.decide(resample.rotate(axis_input, rotation), views, pool)
    seen, weighed = (None, None)
    if opinion is not None:
        seen, weighed = opinion.weighed(rotation, prior, decision.axis, pool)
    posterior = prior.posterior(AXES @ rotation, decision.probabilities, weighed)
    chosen = int(np.argmax(posterior))
    choice = AxisChoice(
        posterior,
        chosen,
        float(posterior[chosen]),
        decision,
        seen,
        decision.inference_ms + (seen.inference_ms if seen else 0.0),
    )
    return rotation.T @ choice.direction, choice, rotation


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
    opinion: SecondOpinion | None = None,
) -> tuple[Refinement, AxisChoice | None, np.ndarray | None]:
    """The CNN's vector ``v0`` made exact by the lines, its axis and sign chosen by AxisUp and
    the views' ``opinion``; returns the refinement, the choice and its frame.

    A vertical found (``find_vertical``) and, with Manhattan evidence, its room frame
    (``room_axes``) are shown to both aligned (``choose_axis``, weighed by the ``prior``).
    Their choice is the answer,
    polished by the lines around it when it is another axis than the vertical found (kept as
    chosen if they refuse). Without any vertical, the refinement is not ``refined`` and the
    decision and frame None.
    """
    found, usable = find_vertical(v0, segments)
    if not usable:
        return found, None, None
    vertical = found.vector
    axes = room_axes(segments, vertical) if found.manhattan_deg >= MIN_MANHATTAN_DEG else None
    up, decision, frame = choose_axis(
        axis_input, axes or [vertical], axis_model, axis_views, pool, prior, opinion
    )
    said = choice_said(decision)
    if sphere.angular_error_deg(up, vertical) < 1.0 and found.refined:
        return replace(found, reason=f"{found.reason}; {said}"), decision, frame
    polished = refine_upright(None, up, segments=segments)
    how = "room frame" if axes else "the vertical found"
    if polished.refined:
        reason = f"{how}: this axis chosen ({said}); refined"
        vector = polished.vector
    else:  # the chosen axis, as the frame gave it
        reason = f"{how}: this axis chosen ({said}); kept as found: {polished.reason}"
        vector = up
    result = replace(
        polished,
        vector=vector,
        refined=True,
        correction_deg=float(sphere.angular_error_deg(vector, v0)),
        reason=reason,
    )
    return result, decision, frame


def choice_said(choice: AxisChoice) -> str:
    """The axis choice in words, for a refinement's reason."""
    said = f"posterior {choice.probability:.2f}"
    if choice.views is None:
        return f"AxisUp: {said}"
    agree = "disagree" if choice.disputed else "agree"
    return f"AxisUp and the views {agree}: {said}"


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
    views_model: ViewJudge | None = None,
) -> UprightResult:
    """f_u(I): the CNN's up vector (with TTA); with ``refine``, sharpened by vanishing points
    and its axis and sign decided by AxisUp (``axis_model``, needed then) weighed by the
    ``orientation`` prior, which may abstain. ``calibration`` maps the raw confidence of a
    refined, line-free or disputed answer to its calibrated value (the raw score without it);
    ``axis_views``: AxisUp's test-time views; ``views_model``: the second opinion on the axis
    (``service.inference.views``; None: AxisUp's alone).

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
    opinion = SecondOpinion.of(views_model, rgb)
    upright_ms, refine_ms = 0.0, 0.0
    for exact in (False, True) if augment else (False,):
        # the single view first; the exact views, less often far off, only if it found nothing
        prior = model.estimate(model_input, exact_views=True, pool=pool) if exact else single
        upright_ms += prior.inference_ms
        start = time.perf_counter()
        refinement, decision, frame = refine_estimate(
            prior.vector, segments, axis_model, axis_input, axis_views, pool, orientation, opinion
        )
        refine_ms += (time.perf_counter() - start) * 1000.0
        if refinement.refined:
            break
    if not refinement.refined and valid is not None and not orientation.uniform:
        # a partial canvas, mostly black to the CNN: the lines searched around the prior too
        start = time.perf_counter()
        refinement, decision, frame = refine_estimate(
            np.asarray(orientation.centre),
            segments,
            axis_model,
            axis_input,
            axis_views,
            pool,
            orientation,
            opinion,
        )
        refine_ms += (time.perf_counter() - start) * 1000.0
    if refinement.refined:
        raw = combined_confidence(
            prior.confidence, refinement.confidence, refinement.correction_deg
        )
        kind = answer_kind(refinement, decision.disputed)
        confidence = calibrated(calibration, kind, raw * decision.probability, orientation.name)
        abstained = orientation.abstains(decision.probability, refinement.vector, decision.disputed)
        suspect = decision.probability < SURE_PROBABILITY or abstained or decision.disputed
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
            abstain_reason(orientation, abstained, decision, "the lines' frame"),
            frame,
        )
    answer = prior
    if augment:
        answer = model.estimate(model_input, first=single.vector, pool=pool)
        upright_ms += answer.inference_ms
    up, decision, frame = choose_axis(
        axis_input, [answer.vector], axis_model, axis_views, pool, orientation, opinion
    )
    upright_ms += decision.inference_ms
    vector = answer.vector
    if decision.axis == DOWN_AXIS:  # the CNN's answer is upside down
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
    kind = answer_kind(refinement, decision.disputed)
    confidence = calibrated(calibration, kind, raw, orientation.name)
    abstained = orientation.abstains(posterior, vector, decision.disputed)
    suspect = (
        answer.flipped_suspect
        or decision.probability < SURE_PROBABILITY
        or abstained
        or decision.disputed
    )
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
        abstain_reason(
            orientation, abstained, decision, "no lines: the CNN's vector alone", posterior
        ),
        frame,
    )


def abstain_reason(
    orientation: OrientationPrior,
    abstained: bool,
    choice: AxisChoice,
    evidence: str,
    posterior: float | None = None,
) -> str | None:
    """Why an answer of this ``choice`` abstained (on what ``evidence``), or None;
    ``posterior``: the answer's, where it is not the choice's own (a line-free answer's)."""
    if not abstained:
        return None
    posterior = choice.probability if posterior is None else posterior
    if choice.disputed:
        return (
            f"{evidence}; AxisUp and the views disagree on which axis is up (posterior of "
            f"the answer {posterior:.2f}): under the {orientation.name} prior a disputed "
            "answer is not acted on"
        )
    return (
        f"{evidence}; the {orientation.name} prior's posterior of the answer is "
        f"{posterior:.2f}, under {orientation.abstain_below:.2f}"
    )
