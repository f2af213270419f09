"""The orientation prior: its density, the posterior over a frame's axes, the abstention, and
level panoramas that ``/pipeline`` must leave as they are."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from service.evaluation import conditions, poses
from service.evaluation.datasets import real_panoramas
from service.geometry import sphere
from service.geometry.vanishing import detect_segments, horizon_lines, refine_upright
from service.inference.axis import AXES
from service.inference.calibration import ConfidenceCalibration
from service.pipeline.engine import Engine, PipelineOptions, UprightOptions
from service.pipeline.orientation import (
    LINE_FREE_ERRORS,
    ORIENTATIONS,
    PRIORS,
    ErrorModel,
    OrientationPrior,
    orientation_prior,
)
from service.pipeline.upright import SHARPENING, sharpen_line_free
from service.synthetic import generate
from tests.conftest import MODELS, ROOT

SHARED_DATA = ROOT.parent / "shared" / "data"


def tilted(deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    t, a = math.radians(deg), math.radians(azimuth_deg)
    return np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)])


@pytest.mark.parametrize("prior", list(PRIORS.values()), ids=list(PRIORS))
def test_the_prior_is_a_density_on_the_sphere(prior):
    """Its mean over an even lattice of directions times 4 pi is 1 (per steradian)."""
    points = sphere.fibonacci_upright_vectors(200_000)
    assert 4 * math.pi * prior.density(points).mean() == pytest.approx(1.0, abs=2e-3)


def test_the_upright_prior_falls_with_the_tilt_to_its_floor():
    prior = PRIORS["upright"]
    densities = [float(prior.density(tilted(t, 40))) for t in (0, 10, 20, 40, 90, 180)]
    assert all(a > b for a, b in itertools.pairwise(densities[:5]))
    assert densities[-1] == pytest.approx(prior.floor / (4 * math.pi), rel=1e-6)
    # the azimuth does not matter
    assert float(prior.density(tilted(25, 0))) == pytest.approx(
        float(prior.density(tilted(25, 200)))
    )


def test_any_gives_axisups_probabilities_back():
    p = np.array([0.05, 0.1, 0.05, 0.1, 0.5, 0.2])
    np.testing.assert_allclose(PRIORS["any"].posterior(AXES, p), p)
    assert PRIORS["any"].core_posterior(tilted(60)) == LINE_FREE_ERRORS.core
    assert not PRIORS["any"].abstains(0.01, tilted(60))
    assert PRIORS["upright"].abstains(0.5, tilted(20))
    assert not PRIORS["upright"].abstains(0.5, tilted(3))  # near level: nothing to decide
    assert not PRIORS["upright"].abstains(0.95, tilted(20))


def test_the_upright_prior_outweighs_a_confident_sideways_answer_but_not_a_certain_one():
    """A level frame (+z up) where AxisUp says +x at 0.97 and +z at 0.01: the prior wins;
    where AxisUp leaves +z a millionth, the evidence wins."""
    prior = PRIORS["upright"]
    unsure = np.array([0.97, 0.005, 0.005, 0.005, 0.01, 0.005])
    assert int(np.argmax(prior.posterior(AXES, unsure))) == 4
    assert int(np.argmax(PRIORS["any"].posterior(AXES, unsure))) == 0
    certain = np.array([1.0 - 5e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
    assert int(np.argmax(prior.posterior(AXES, certain))) == 0


def test_the_views_evidence_is_a_factor_of_its_own():
    """P^power exp(b E) p(u), normalised: with the prior's density equal at two candidates,
    their posterior odds are the evidence's odds times exp of the views' difference."""
    candidates = np.stack([tilted(10, 0), tilted(10, 180), tilted(100, 90)])
    p = np.array([0.6, 0.3, 0.1])
    views = np.array([-3.0, -0.5, -8.0])
    for prior in PRIORS.values():
        posterior = prior.posterior(candidates, p, views)
        odds = (0.6 / 0.3) ** prior.evidence_power * math.exp(-3.0 + 0.5)
        assert posterior[0] / posterior[1] == pytest.approx(odds)
        assert posterior.sum() == pytest.approx(1.0)
    # views of no preference change nothing
    np.testing.assert_allclose(
        PRIORS["upright"].posterior(candidates, p, np.full(3, -2.0)),
        PRIORS["upright"].posterior(candidates, p),
    )


def test_a_disputed_answer_abstains_where_the_prior_abstains_at_all():
    """Disagreement between the two opinions is doubt: under ``upright`` a tilted disputed
    answer abstains however sure its posterior; near level, or under ``any``, it does not."""
    upright, uniform = PRIORS["upright"], PRIORS["any"]
    assert upright.abstains(0.999, tilted(20), disputed=True)
    assert not upright.abstains(0.999, tilted(20))
    assert not upright.abstains(0.999, tilted(3), disputed=True)
    assert not uniform.abstains(0.999, tilted(60), disputed=True)


def test_a_tilted_frame_is_judged_by_the_tilt_of_each_axis():
    """The candidates are the frame's axes in the input's frame: of two equally likely
    axes, the one nearer the input's +z wins."""
    candidates = np.stack([tilted(10, 0), tilted(80, 180), tilted(90, 90)])
    posterior = PRIORS["upright"].posterior(candidates, np.array([0.4, 0.4, 0.2]))
    assert posterior[0] > 0.9 and posterior.sum() == pytest.approx(1.0)


def test_the_core_posterior_falls_as_the_estimate_leaves_the_level():
    prior = PRIORS["upright"]
    values = [prior.core_posterior(tilted(t)) for t in (0, 14, 30, 45)]
    assert all(a > b for a, b in itertools.pairwise(values))
    # a sharper core and a wider tail make the core more likely at small tilts
    sharp = ErrorModel(0.55, 1.0, 30.0)
    assert prior.core_posterior(tilted(2), sharp) > prior.core_posterior(tilted(2))


def test_invalid_priors_and_names_are_refused():
    with pytest.raises(ValueError, match="orientation"):
        orientation_prior("sideways")
    with pytest.raises(ValueError, match="invalid"):
        OrientationPrior("bad", sigma_deg=20.0, floor=1.5)
    assert orientation_prior("upright") is PRIORS["upright"]


@pytest.fixture(scope="module")
def engine():
    loaded = Engine.load(MODELS)
    yield loaded
    loaded.close()


def level_views() -> list[tuple[str, np.ndarray]]:
    """Level synthetic rooms and outdoor scenes under capture conditions, and up to six real
    panoramas of ``../shared/data`` when it is there."""
    views = []
    for seed, kind, condition in [
        (11, "indoor", "none"),
        (12, "indoor", "camera"),
        (13, "outdoor", "none"),
        (14, "indoor", "jpeg"),
        (15, "outdoor", "camera"),
    ]:
        scene = generate(seed, height=256, kind=kind).rgb
        rng = np.random.default_rng(seed)
        views.append(
            (f"{kind} {seed} {condition}", conditions.captured(scene, sphere.UP, condition, rng))
        )
    if SHARED_DATA.is_dir():
        found = real_panoramas(SHARED_DATA / "panoramas", SHARED_DATA / "hdri")
        for panorama in found[:: max(1, len(found) // 6)][:6]:
            image = poses.load_rgb_panorama(panorama.path)
            image = conditions.captured(image, sphere.UP, "small", np.random.default_rng(0))
            views.append((Path(panorama.path).name, image))
    return views


@pytest.mark.slow
def test_level_panoramas_come_out_of_the_pipeline_as_they_are(engine):
    """The default prior never rotates a level capture: the aligned image is the input."""
    for name, image in level_views():
        result = engine.run_pipeline(image, PipelineOptions())
        assert not result.applied, (name, result.tilt_deg, result.applied_reason)
        assert np.array_equal(result.aligned_image, image), name
        assert result.upright is not None and result.upright.orientation == "upright"


def test_a_tilted_room_is_still_aligned_under_the_upright_prior(engine):
    room = generate(21, height=256, kind="indoor").rgb
    v = sphere.pitch_roll_to_vector(20.0, -12.0)
    result = engine.run_pipeline(poses.tilt(room, v), PipelineOptions())
    assert result.applied and not result.upright.abstained
    assert sphere.angular_error_deg(result.vector, v) < 2.0
    assert "rotated" in result.applied_reason


def sky_and_ground(height: int = 256, blend_deg: float = 0.0) -> np.ndarray:
    """A line-free outdoor panorama: a sky brightening upwards over a textured dark ground,
    meeting at the horizon in an edge (``blend_deg`` 0: horizon lines, a sea's) or blended
    over ``blend_deg`` degrees of latitude (no segment at all)."""
    lat = np.linspace(90, -90, height)[:, None, None]
    sky = np.clip(150 + 0.9 * lat, 0, 255) * np.array([0.8, 0.9, 1.0])
    noise = cv2.GaussianBlur(np.random.default_rng(5).normal(0, 1, (height, 2 * height)), (0, 0), 3)
    ground = (60 + 20 * noise[..., None]) * np.array([0.6, 0.55, 0.4])
    share = lat > 0 if blend_deg == 0 else np.clip(lat / blend_deg + 0.5, 0.0, 1.0)
    image = (share * sky + (1 - share) * ground) * np.ones((height, 2 * height, 3))
    return np.clip(cv2.GaussianBlur(image.astype(np.float32), (0, 0), 2), 0, 255).astype(np.uint8)


def test_a_line_free_tilted_answer_abstains_and_is_left_as_it_is(engine):
    """No lines: the CNN's vector alone is not enough to rotate a panorama under ``upright``
    (the answer abstains, says why, and is flagged); ``any`` acts on it; level, the answer
    is near level and nothing is left to decide."""
    image = poses.tilt(sky_and_ground(blend_deg=12.0), sphere.pitch_roll_to_vector(0.0, 22.0))
    upright = engine.estimate_upright(image, UprightOptions())
    assert not (upright.refinement and upright.refinement.refined)
    assert sphere.tilt_deg(upright.vector) > 14.0
    assert upright.abstained and upright.flipped_suspect and "CNN" in upright.abstain_reason
    aligned, _ = engine.align_answer(image, upright.vector, upright)
    assert np.array_equal(aligned, image)  # output=image too
    result = engine.run_pipeline(image, PipelineOptions())
    assert not result.applied and result.applied_reason.startswith("abstained")
    assert np.array_equal(result.aligned_image, image)
    anything = engine.run_pipeline(image, PipelineOptions(UprightOptions(orientation="any")))
    assert anything.applied and not anything.upright.abstained
    answer = anything.upright
    assert not np.array_equal(engine.align_answer(image, answer.vector, answer)[0], image)
    level = engine.estimate_upright(sky_and_ground(), UprightOptions())
    assert sphere.tilt_deg(level.vector) < 5.0 and not level.abstained


def poles(count: int, height: int = 256) -> np.ndarray:
    """``sky_and_ground`` (blended: no horizon lines) with ``count`` thin dark vertical poles
    evenly spaced around, from 15 degrees below to 35 above the horizon: a true vertical, on
    too few distinct great circles for the full search (an even count pairs them up, opposite
    poles on one circle)."""
    image = sky_and_ground(height, blend_deg=12.0).astype(np.float64)
    d = sphere.equirect_directions(height, 2 * height)
    lat = np.degrees(sphere.latitudes(height))[:, None]
    for lon in np.linspace(0.0, 2.0 * math.pi, count, endpoint=False) + 0.3:
        foot = sphere.lonlat_to_direction(lon, 0.0)
        on = np.abs(d @ np.cross(sphere.UP, foot)) < math.sin(math.radians(0.6))
        image[on & (d @ foot > 0) & (lat > -15) & (lat < 35)] = 30.0
    return np.clip(image, 0, 255).astype(np.uint8)


def turned(v: np.ndarray, angle_deg: float) -> np.ndarray:
    """``v`` turned by ``angle_deg`` towards +x (``v`` not along +-x)."""
    side = np.cross(v, np.cross([1.0, 0.0, 0.0], v))
    side /= np.linalg.norm(side)
    a = math.radians(angle_deg)
    return math.cos(a) * v + math.sin(a) * side


def test_a_few_poles_sharpen_a_line_free_answer_which_is_still_weighed_as_one(engine):
    v = sphere.pitch_roll_to_vector(-20.0, 12.0)
    image = poles(5, 512)
    image = poses.tilt(image, v)
    segments = detect_segments(image)
    near = turned(v, 6.0)
    full = refine_upright(None, near, segments=segments)
    assert not full.refined  # too few distinct lines for the full search
    found = sharpen_line_free(near, segments)
    assert found.weak and found.refined and "weak vertical" in found.reason
    assert sphere.angular_error_deg(found.vector, v) < 0.5
    far = turned(v, SHARPENING.gate_deg + 4.0)  # the poles' vertical lies beyond the gate: kept
    assert sharpen_line_free(far, segments) is None
    paired = detect_segments(poses.tilt(poles(4, 512), v))  # 4 poles: 2 great circles
    assert sharpen_line_free(near, paired) is None
    result = engine.estimate_upright(image, UprightOptions())
    assert result.refinement.weak and sphere.angular_error_deg(result.vector, v) < 0.5
    # weighed as a line-free answer: a tilted one is not acted on under ``upright``
    assert result.abstained and "CNN" in result.abstain_reason
    anything = engine.estimate_upright(image, UprightOptions(orientation="any"))
    assert anything.refinement.weak and not anything.abstained


@pytest.mark.parametrize("pitch_roll", [(8.0, -6.0), (0.0, 22.0)])
def test_the_horizon_lines_of_a_sea_sharpen_a_line_free_answer(engine, pitch_roll):
    """A sky over a sea, its horizon an edge all around: no vertical, but one great circle of
    segments whose normal is up. Sharpened, still weighed as a line-free answer."""
    v = sphere.pitch_roll_to_vector(*pitch_roll)
    image = poses.tilt(sky_and_ground(512), v)
    segments = detect_segments(image)
    found = horizon_lines(segments, turned(v, 6.0))
    assert found is not None and found.sectors >= SHARPENING.horizon_min_sectors
    assert sphere.angular_error_deg(found.vector, v) < 0.5
    assert horizon_lines(segments, turned(v, 25.0)) is None  # beyond the gate: nothing
    result = engine.estimate_upright(image, UprightOptions())
    assert result.refinement.weak and "horizon" in result.refinement.reason
    assert sphere.angular_error_deg(result.vector, v) < 0.5
    assert result.abstained == (sphere.tilt_deg(v) >= 5.0)  # as a line-free answer
    blended = engine.estimate_upright(poses.tilt(sky_and_ground(512, 12.0), v), UprightOptions())
    assert not blended.refinement.refined  # no edge, no horizon lines: the CNN's answer


def test_a_sharpened_answer_is_given_the_confidence_of_a_line_free_one(engine, tmp_path):
    """A room (the lines find its frame), poles on a sky (a weak vertical sharpens the CNN's
    answer) and a sky over a blurred ground (the CNN alone), through a calibration whose two
    tables are constants of their own: the sharpened answer is weighed as a line-free one."""
    values = {"refined": 0.91, "line_free": 0.33, "disputed": 0.05}
    tables = {kind: {"scores": [0.0, 1.0], "values": [value] * 2} for kind, value in values.items()}
    path = tmp_path / "confidence.json"
    path.write_text(json.dumps(tables | {"upright": tables}))
    calibration = ConfidenceCalibration.load(path)
    served = Engine(engine.upright, engine.axis, calibration=calibration, views=engine.views)
    v = sphere.pitch_roll_to_vector(-20.0, 12.0)
    scenes = [
        ("refined", generate(5, height=256, kind="indoor").rgb, False),
        ("line_free", poles(5, 512), True),
        ("line_free", sky_and_ground(512, 12.0), False),
    ]
    try:
        for kind, scene, sharpened in scenes:
            for orientation in ORIENTATIONS:
                options = UprightOptions(orientation=orientation)
                result = served.estimate_upright(poses.tilt(scene, v), options)
                assert (result.kind, result.confidence) == (kind, pytest.approx(values[kind]))
                assert result.refinement.weak == sharpened
    finally:
        served.close()
