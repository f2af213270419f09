"""Vanishing-point refinement of the up vector and the axis decision on synthetic panoramas."""

from __future__ import annotations

import dataclasses
import functools
import math
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from service import synthetic
from service.evaluation.conditions import underexpose
from service.geometry import resample, sphere
from service.geometry.vanishing import (
    MIN_CONVERGING_LINES,
    MIN_MANHATTAN_DEG,
    LineSegments,
    azimuth_sectors,
    detect_segments,
    distinct_lines,
    level_percentiles,
    line_image,
    manhattan_axes,
    manhattan_yaw,
    refine_upright,
    room_axes,
    stretch_levels,
)
from service.inference.axis import UP_AXIS, AxisClassifier
from service.inference.upright import UprightEstimator
from service.pipeline.upright import (
    LINE_VIEW_PARTS,
    combined_confidence,
    estimate_upright,
    frame_rotation,
    refine_estimate,
)
from tests.conftest import MODELS

# seed -> true up vector of the tilted room (seeds 0..3: box, box, L-shaped, box)
TILTS = {
    0: sphere.pitch_roll_to_vector(18.0, -25.0),
    1: sphere.pitch_roll_to_vector(-30.0, 10.0),
    2: sphere.pitch_roll_to_vector(5.0, 33.0),
    3: sphere.pitch_roll_to_vector(-12.0, -8.0),
}


@functools.cache
def scene(seed: int, kind: str = "indoor") -> synthetic.SyntheticScene:
    return synthetic.generate(seed, 512, kind=kind)


def tilted(image: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``image`` (upright) as if its up vector were ``v``."""
    return resample.rotate(image, sphere.align_rotation(v).T)


@functools.cache
def tilted_room(seed: int) -> np.ndarray:
    return tilted(scene(seed).rgb, TILTS[seed])


def perturb(v: np.ndarray, angle_deg: float, towards: float = 0.7) -> np.ndarray:
    """``v`` turned by ``angle_deg`` about an axis ⟂ v picked by ``towards`` (radians)."""
    e1 = np.cross(v, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    axis = math.cos(towards) * e1 + math.sin(towards) * np.cross(v, e1)
    return sphere.axis_angle_matrix(axis, math.radians(angle_deg)) @ v


def wall_yaw(seed: int) -> float:
    """Longitude in [-45, 45) of the first wall's direction in the upright panorama."""
    room = np.asarray(scene(seed).params["room"])
    edge = room[1] - room[0]
    return (-math.degrees(math.atan2(edge[1], edge[0])) + 45.0) % 90.0 - 45.0


def yaw_difference(a: float, b: float) -> float:
    return abs((a - b + 45.0) % 90.0 - 45.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_refines_tilted_rooms(seed):
    v = TILTS[seed]
    v0 = perturb(v, 10.0, towards=seed)
    result = refine_upright(tilted_room(seed), v0)
    error = sphere.angular_error_deg(result.vector, v)
    assert result.refined and result.reason == "refined"
    assert error < 0.5, error
    assert error < sphere.angular_error_deg(v0, v) / 20.0  # far better than the prior
    assert np.linalg.norm(result.vector) == pytest.approx(1.0)
    assert result.inliers >= 20 and result.azimuth_coverage >= 3 and result.lines >= 12
    assert result.residual_deg < 0.5
    assert 0.3 < result.confidence <= 1.0
    assert result.correction_deg == pytest.approx(sphere.angular_error_deg(result.vector, v0))


def test_precomputed_segments_give_the_same_result():
    image = tilted_room(3)
    v0 = perturb(TILTS[3], 12.0)
    segments = detect_segments(image)
    assert len(segments) > 100
    a, b = refine_upright(image, v0), refine_upright(None, v0, segments=segments)
    np.testing.assert_array_equal(a.vector, b.vector)
    assert sphere.angular_error_deg(a.vector, TILTS[3]) < 0.5
    with pytest.raises(ValueError, match="image or its segments"):
        refine_upright(None, v0)


def test_sign_follows_the_prior():
    v = TILTS[0]
    # the prior says up is (nearly) the true down: the vertical found is the same great-circle
    # pencil, its sign is the prior's
    v0 = perturb(-v, 10.0)
    result = refine_upright(tilted_room(0), v0)
    assert result.refined
    assert sphere.angular_error_deg(result.vector, -v) < 0.5
    assert float(result.vector @ v0) > 0
    # a wide gate and a prior 60 degrees off: whatever is found keeps the prior's hemisphere
    v0 = perturb(v, 60.0, towards=2.0)
    result = refine_upright(tilted_room(0), v0, max_deviation_deg=70.0)
    assert float(result.vector @ v0) > 0
    assert sphere.angular_error_deg(result.vector, v0) <= 70.0


def bare_outdoor(seed: int) -> np.ndarray:
    """An outdoor scene with every object removed: textured ground (here tiles) and sky."""
    described = synthetic.describe(seed, "outdoor")
    return synthetic.render(dataclasses.replace(described, prisms=[], spheres=[]), 512).rgb


def lineless_images() -> dict[str, np.ndarray]:
    h = 256
    rng = np.random.default_rng(0)
    gradient = np.repeat(np.linspace(0, 255, 2 * h).astype(np.uint8)[None], h, axis=0)
    clouds = cv2.GaussianBlur(rng.normal(128, 60, (h, 2 * h)), (0, 0), 6)
    return {
        "constant": np.full((h, 2 * h, 3), 90, np.uint8),
        "gradient": np.dstack([gradient, gradient[:, ::-1], gradient]),
        "noise": rng.integers(0, 256, (h, 2 * h, 3), dtype=np.uint8),
        "clouds": np.clip(clouds, 0, 255).astype(np.uint8),
        # a regular tile grid on the ground once "refined" 27 degrees off; must fall back
        "tiled ground": tilted(bare_outdoor(3), TILTS[1]),
    }


@pytest.mark.parametrize("name", list(lineless_images()))
def test_falls_back_without_lines(name):
    image = lineless_images()[name]
    v0 = np.array([0.2, -0.3, 2.0])  # not unit length: the fallback is v0 normalised
    result = refine_upright(image, v0)
    assert not result.refined
    np.testing.assert_array_equal(result.vector, sphere.as_unit_vector(v0))
    assert result.reason and result.reason != "refined"
    assert result.confidence < 0.3


def test_outdoor_scene_with_buildings_is_refined():
    # the generator's streets have buildings, poles and trees: real vertical lines
    v = TILTS[2]
    result = refine_upright(tilted(scene(0, "outdoor").rgb, v), perturb(v, 10.0))
    assert result.refined
    assert sphere.angular_error_deg(result.vector, v) < 0.5


def test_far_prior_is_not_refined_to_a_wrong_vertical():
    v = TILTS[0]
    image = tilted_room(0)
    up_to_image = sphere.align_rotation(v).T  # upright frame -> the tilted image's frame
    for seed_yaw_offset in (45.0, 0.0):  # between two room axes, then towards one
        lam = math.radians(wall_yaw(0) + seed_yaw_offset)
        v0 = up_to_image @ sphere.lonlat_to_direction(lam, math.radians(10.0))  # 80 degrees off
        result = refine_upright(image, v0)
        # the documented contract: v0 itself, or a vertical within the gate of v0
        if result.refined:
            assert sphere.angular_error_deg(result.vector, v0) <= 30.0
        else:
            np.testing.assert_array_equal(result.vector, sphere.as_unit_vector(v0))
        if seed_yaw_offset == 45.0:  # no line family within 30 degrees: it must fall back
            assert not result.refined


def test_input_dtypes_and_sizes():
    v = TILTS[1]
    v0 = perturb(v, 8.0)
    rgb = tilted_room(1)
    variants = {
        "uint16": rgb.astype(np.uint16) * 257,
        "grey": cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY),
        "float32": rgb.astype(np.float32) / 255.0,
        "rgba": np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]),
        "2048x1024": cv2.resize(rgb, (2048, 1024), interpolation=cv2.INTER_LINEAR),
        "512x256": cv2.resize(rgb, (512, 256), interpolation=cv2.INTER_AREA),
    }
    for name, image in variants.items():
        result = refine_upright(image, v0)
        assert result.refined, name
        assert sphere.angular_error_deg(result.vector, v) < 0.5, name
    with pytest.raises(ValueError, match="equirectangular"):
        refine_upright(rgb[:, :500], v0)
    with pytest.raises(ValueError):
        refine_upright(rgb, [0.0, 0.0, 0.0])


def test_meridian_edges_give_great_circles_through_the_poles():
    # black left half, white right half: the edges are the meridians lon = 0 and lon = 180,
    # the great circle with normal +-y. It checks the views, LSD's pixel convention and the
    # endpoint-to-direction mapping together.
    image = np.zeros((256, 512), np.uint8)
    image[:, 256:] = 255
    segments = detect_segments(image)
    assert len(segments) >= 4
    long = segments.lengths > math.radians(5.0)
    assert np.count_nonzero(long) >= 4
    # every long segment lies on that great circle to within 0.05 degrees
    off_circle = np.degrees(np.arccos(np.clip(np.abs(segments.normals[long][:, 1]), 0.0, 1.0)))
    assert off_circle.max() < 0.05, off_circle.max()


def test_azimuth_sectors_and_distinct_lines():
    v = sphere.as_unit_vector([0.2, 0.1, 1.0])
    e1 = sphere.as_unit_vector(np.cross(v, [1.0, 0.0, 0.0]))
    e2 = np.cross(v, e1)
    angles = np.radians([11.0, 13.0, 101.0, 191.0, 281.0, 152.0])
    mids = np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2
    mids = (mids + 0.3 * v) / np.linalg.norm(mids + 0.3 * v, axis=1, keepdims=True)
    sectors = azimuth_sectors(mids, v, np.arange(1.0, 7.0))
    assert sectors.shape == (8,) and sectors.sum() == pytest.approx(21.0)
    assert np.count_nonzero(sectors) == 5  # 11 and 13 degrees share a 45 degree sector
    # 11 and 191 degrees are the two halves of one great circle, 13 is in its 5 degree bin
    assert distinct_lines(mids, v) == 3
    assert distinct_lines(np.array([v]), v) == 0  # the vanishing point itself has no azimuth


def test_manhattan_yaw_faces_a_wall():
    for seed in (0, 3):
        want = wall_yaw(seed)
        yaw = manhattan_yaw(scene(seed).rgb, [0.0, 0.0, 1.0])
        assert yaw is not None and -45.0 <= yaw < 45.0
        assert yaw_difference(yaw, want) < 0.5, (seed, yaw, want)
    # on a tilted image with its refined vertical the yaw is that of the aligned panorama
    v0 = perturb(TILTS[0], 10.0)
    refined = refine_upright(tilted_room(0), v0)
    yaw = manhattan_yaw(tilted_room(0), refined.vector)
    assert yaw is not None and yaw_difference(yaw, wall_yaw(0)) < 0.5
    # the rotation it documents puts a room axis at the image centre: the wall direction of
    # the aligned image, turned by yaw_matrix(yaw), is (nearly) +-x or +-y
    wall = sphere.lonlat_to_direction(math.radians(wall_yaw(0)), 0.0)
    turned = sphere.yaw_matrix(math.radians(yaw)) @ wall
    assert np.abs(turned).max() > math.cos(math.radians(0.5))
    assert manhattan_yaw(lineless_images()["noise"], [0.0, 0.0, 1.0]) is None


def test_manhattan_evidence_accepts_a_vertical_outnumbered_by_horizontal_edges():
    # a room whose long floor and ceiling edges outnumber its vertical ones near the prior:
    # too small a support share on its own, but the horizontal vanishing points of a frame
    # with that vertical gather thousands of degrees of segments
    v = sphere.pitch_roll_to_vector(-35.45, -79.77)
    room = tilted(synthetic.generate(2_000_005, 512, kind="indoor").rgb, v)
    v0 = perturb(v, 10.0)
    result = refine_upright(room, v0)
    assert result.refined and sphere.angular_error_deg(result.vector, v) < 0.3
    assert result.support_share < 0.35 and result.manhattan_deg >= MIN_MANHATTAN_DEG
    strict = refine_upright(room, v0, min_manhattan_deg=math.inf, min_converging_lines=math.inf)
    assert not strict.refined and "horizontal vanishing points" in strict.reason
    np.testing.assert_allclose(strict.vector, v0 / np.linalg.norm(v0))


def leaning_trunks(
    count: int = 30, branches: int = 120, lean_deg: float = 6.0, height: int = 512
) -> np.ndarray:
    """An upright panorama of a forest on blurred noise: ``count`` dark trunks (1.5 degrees
    wide, from 40 degrees below to 30 degrees above the horizon), each leaning up to ``lean_deg``
    in a random direction, and ``branches`` straight 20-degree branches steeper than 60 degrees
    at random angles. Many lines through points near the zenith, none exactly through it, and
    as many long segments that miss it; no room frame."""
    rng = np.random.default_rng(7)
    d = sphere.equirect_directions(height, 2 * height)
    lat = np.degrees(sphere.latitudes(height))[:, None]
    image = cv2.GaussianBlur(rng.normal(150, 40, (height, 2 * height)), (0, 0), 4)

    def paint(normal: np.ndarray, centre: np.ndarray, half_arc_deg: float, where=True) -> None:
        on = np.abs(d @ (normal / np.linalg.norm(normal))) < math.sin(math.radians(0.75))
        image[on & (d @ centre > math.cos(math.radians(half_arc_deg))) & where] = 40.0

    for lon in rng.uniform(0, 2 * math.pi, count):
        top = perturb(sphere.UP, rng.uniform(0, lean_deg), rng.uniform(0, 6.3))
        foot = sphere.lonlat_to_direction(lon, 0.0)
        paint(np.cross(top, foot), foot, 60.0, (lat > -40) & (lat < 30))
    for _ in range(branches):
        lon, lat_rad = rng.uniform(0, 2 * math.pi), math.radians(rng.uniform(0, 30))
        centre = sphere.lonlat_to_direction(lon, lat_rad)
        east = np.cross(sphere.UP, centre)
        east /= np.linalg.norm(east)
        slope = math.radians(rng.choice([-1, 1]) * rng.uniform(60, 85))  # from the horizontal
        along = math.cos(slope) * east + math.sin(slope) * np.cross(centre, east)
        paint(np.cross(centre, along), centre, 10.0)
    return np.clip(image, 0, 255).astype(np.uint8)


def test_converging_lines_accept_a_vertical_without_a_room_frame():
    # a forest: its trunks lean, few are within the 1-degree inlier tolerance (a small support
    # share) and there is no room frame, but 20+ distinct lines all around meet near the vertical
    v = TILTS[1]
    forest = tilted(leaning_trunks(), v)
    v0 = perturb(v, 12.0)
    result = refine_upright(forest, v0)
    assert result.refined and sphere.angular_error_deg(result.vector, v) < 1.5
    assert result.support_share < 0.35 and result.manhattan_deg < MIN_MANHATTAN_DEG
    assert result.lines >= MIN_CONVERGING_LINES
    strict = refine_upright(forest, v0, min_converging_lines=math.inf)
    assert not strict.refined and "distinct lines converge" in strict.reason
    # a dozen trunks among the branches is not enough
    sparse = refine_upright(tilted(leaning_trunks(count=12), v), v0)
    assert not sparse.refined and sparse.lines < MIN_CONVERGING_LINES
    assert "distinct lines converge" in sparse.reason


def arc(centre: np.ndarray, towards: np.ndarray, half_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """End points of the arc of ``2 * half_deg`` centred on ``centre`` along the great circle
    through ``centre`` and ``towards``."""
    tangent = towards - (towards @ centre) * centre
    tangent /= np.linalg.norm(tangent)
    h = math.radians(half_deg)
    return math.cos(h) * centre - math.sin(h) * tangent, math.cos(h) * centre + math.sin(
        h
    ) * tangent


def segments_of(ends: list[tuple[np.ndarray, np.ndarray]], rotation: np.ndarray) -> LineSegments:
    """``LineSegments`` of arcs (end points in the upright frame) seen in a tilted image."""
    d1 = np.array([a for a, _ in ends]) @ rotation.T
    d2 = np.array([b for _, b in ends]) @ rotation.T
    return LineSegments.from_endpoints(d1, d2)


def test_the_line_family_of_a_room_frame_beats_a_stronger_bundle_near_it():
    # a room (vertical edges, floor and ceiling edges towards two horizontal vanishing points)
    # and a bundle of more vertical-looking lines meeting 6 degrees from the true vertical
    # (curtain folds, say): the bundle has more support, the room's frame explains more
    rng = np.random.default_rng(4)
    up = sphere.UP
    bundle_point = perturb(up, 6.0)
    walls = [sphere.lonlat_to_direction(math.radians(a), 0.0) for a in (0.0, 90.0)]
    vertical, bundle, horizontal = [], [], []
    for az in rng.uniform(0, 2 * math.pi, 30):
        vertical.append(arc(sphere.lonlat_to_direction(az, math.radians(10)), up, 7.0))
    for az in rng.uniform(0, 2 * math.pi, 36):
        bundle.append(arc(sphere.lonlat_to_direction(az, math.radians(10)), bundle_point, 7.0))
    for k in range(48):
        centre = sphere.lonlat_to_direction(
            rng.uniform(0, 2 * math.pi), math.radians(rng.choice([-35, 35]))
        )
        horizontal.append(arc(centre, walls[k % 2], 7.0))
    tilt = sphere.align_rotation(TILTS[1]).T  # upright frame -> image frame
    v, p = tilt @ up, tilt @ bundle_point
    v0 = perturb(sphere.as_unit_vector(v + p), 8.0)
    room = refine_upright(None, v0, segments=segments_of(vertical + bundle + horizontal, tilt))
    assert room.refined and sphere.angular_error_deg(room.vector, v) < 0.05
    # without the floor and ceiling edges nothing tells the families apart: the bundle wins
    no_frame = refine_upright(None, v0, segments=segments_of(vertical + bundle, tilt))
    assert no_frame.refined and sphere.angular_error_deg(no_frame.vector, p) < 0.05


def test_manhattan_support_is_large_only_at_a_room_frame():
    segments = detect_segments(tilted_room(0))
    _yaw, support = manhattan_axes(segments, TILTS[0])
    assert support > 800.0
    # a wrong vertical (15 degrees off) breaks the frame: far less meets at its horizon axes
    assert manhattan_axes(segments, perturb(TILTS[0], 15.0))[1] < support / 3
    # scenes without a room (noise, clouds, a tiled floor) stay below the refinement's threshold
    for name, image in lineless_images().items():
        axes = manhattan_axes(detect_segments(image), [0.0, 0.0, 1.0])
        assert axes is None or axes[1] < MIN_MANHATTAN_DEG, name


@functools.cache
def shipped_vectorup() -> UprightEstimator:
    """The VectorUp the service runs."""
    return UprightEstimator.from_models_dir(MODELS, threads=1)


@functools.cache
def shipped_axisup() -> AxisClassifier:
    """The AxisUp the service runs."""
    return AxisClassifier.from_models_dir(MODELS, threads=1)


def decide(image: np.ndarray, v0: np.ndarray, segments: LineSegments | None = None):
    """``refine_estimate`` as the service calls it, with AxisUp alone: the refinement and the
    decision."""
    segments = detect_segments(image) if segments is None else segments
    axis = shipped_axisup()
    return refine_estimate(v0, segments, axis, axis.model_input(image))[:2]


def test_a_prior_beyond_the_gate_is_refined_through_the_room_frame():
    # the CNN 38 degrees off: outside refine_upright's 30-degree gate, inside the wide search
    v = TILTS[0]
    image = tilted_room(0)
    v0 = perturb(v, 38.0, towards=1.0)
    segments = detect_segments(image)
    assert not refine_upright(None, v0, segments=segments).refined
    result, decision = decide(image, v0, segments)
    assert result.refined and sphere.angular_error_deg(result.vector, v) < 0.5
    assert "AxisUp" in result.reason and decision.probability > 0.5
    assert result.manhattan_deg >= MIN_MANHATTAN_DEG


def test_a_horizontal_room_axis_near_the_prior_gives_way_to_the_axis_axisup_sees_up():
    # the prior 35 degrees from a horizontal room axis (55 from the true vertical): the wide
    # search finds that axis, and AxisUp, shown the room frame aligned, picks the true one
    v = TILTS[0]
    image = tilted_room(0)
    up_to_image = sphere.align_rotation(v).T
    axis_lon = math.radians(wall_yaw(0))
    v0 = up_to_image @ sphere.lonlat_to_direction(axis_lon, math.radians(35.0))
    horizontal_axis = up_to_image @ sphere.lonlat_to_direction(axis_lon, 0.0)
    segments = detect_segments(image)
    wide = refine_upright(None, v0, max_deviation_deg=45.0, segments=segments)
    assert wide.refined and sphere.angular_error_deg(wide.vector, horizontal_axis) < 1.0
    result, _ = decide(image, v0, segments)
    assert result.refined and sphere.angular_error_deg(result.vector, v) < 0.5
    assert result.reason.startswith("room frame")


@pytest.mark.parametrize("seed", [0, 2])
def test_an_upside_down_prior_is_turned_over(seed):
    # a camera hanging from the ceiling, and a CNN that did not notice: 170 degrees off
    v = TILTS[seed]
    image = tilted_room(seed)
    v0 = perturb(v, 170.0)
    segments = detect_segments(image)
    inverted = refine_upright(None, v0, segments=segments)  # the sign follows the prior
    assert inverted.refined and sphere.angular_error_deg(inverted.vector, -v) < 0.5
    result, _ = decide(image, v0, segments)
    assert result.refined and sphere.angular_error_deg(result.vector, v) < 0.5


def test_room_axes_are_the_frame_of_the_room():
    v = TILTS[1]
    segments = detect_segments(tilted_room(1))
    axes = room_axes(segments, perturb(v, 0.3))
    assert axes is not None
    gram = np.array(axes) @ np.array(axes).T
    np.testing.assert_allclose(gram, np.eye(3), atol=1e-9)  # orthonormal
    # the horizontal axes are the room's walls: in the upright frame at the wall's longitude
    upright = [sphere.align_rotation(v) @ a for a in axes[1:]]
    longitudes = sorted(math.degrees(math.atan2(-u[1], u[0])) for u in upright)
    assert any(yaw_difference(lon, wall_yaw(1)) < 1.0 for lon in longitudes)
    assert max(abs(u[2]) for u in upright) < math.sin(math.radians(1.0))
    rotation = frame_rotation(axes)
    np.testing.assert_allclose(rotation @ axes[0], [0.0, 0.0, 1.0], atol=1e-9)
    assert np.linalg.det(rotation) == pytest.approx(1.0)


def test_a_refused_candidate_is_not_handed_to_axisup():
    # a dozen leaning trunks: refine_upright finds a candidate and refuses it; the policy keeps
    # the CNN's vector instead of letting AxisUp turn the weak candidate into an answer
    v = TILTS[1]
    sparse = tilted(leaning_trunks(count=12), v)
    v0 = perturb(v, 12.0)
    candidate = refine_upright(sparse, v0)
    assert not candidate.refined and not math.isnan(candidate.correction_deg)
    result, decision = decide(sparse, v0)
    assert not result.refined and decision is None


@pytest.mark.parametrize("name", ["constant", "noise", "clouds"])
def test_without_lines_there_is_no_vertical_to_decide(name):
    image = lineless_images()[name]
    result, decision = decide(image, sphere.as_unit_vector([0.9, 0.1, -0.3]))
    assert not result.refined and decision is None


def test_a_tiled_ground_is_a_frame_whose_upright_axis_axisup_picks():
    # the tile grid's two line families and the ground's normal: refine_upright alone finds
    # no vertical (3 distinct lines), AxisUp sees the ground's normal up
    image = lineless_images()["tiled ground"]
    v0 = sphere.as_unit_vector([0.9, 0.1, -0.3])  # 139 degrees off
    result, _ = decide(image, v0)
    assert result.refined and sphere.angular_error_deg(result.vector, TILTS[1]) < 1.0
    assert "kept as found" in result.reason


def test_a_refinement_onto_a_horizontal_axis_is_shown_to_axisup():
    # a vertical found near a prior that lies 12 degrees from a horizontal axis is not taken
    # on trust: AxisUp sees that axis on its side, and the true one wins
    v = TILTS[3]
    image = tilted_room(3)
    up_to_image = sphere.align_rotation(v).T
    axis_lon = math.radians(wall_yaw(3) + 90.0)
    horizontal_axis = up_to_image @ sphere.lonlat_to_direction(axis_lon, 0.0)
    v0 = up_to_image @ sphere.lonlat_to_direction(axis_lon, math.radians(12.0))
    segments = detect_segments(image)
    near = refine_upright(None, v0, segments=segments)
    assert near.refined and sphere.angular_error_deg(near.vector, horizontal_axis) < 1.0
    result, _ = decide(image, v0, segments)
    assert result.refined and sphere.angular_error_deg(result.vector, v) < 0.5
    assert result.reason.startswith("room frame")


def test_the_lines_refine_the_single_view_and_line_free_scenes_get_the_horizon_views():
    model, axis = shipped_vectorup(), shipped_axisup()
    bare = tilted(bare_outdoor(5), TILTS[2])  # ground and sky: no vertical to refine
    small = model.model_input(bare)
    result = estimate_upright(bare, model, axis)
    # only the far edge of the ground, on the horizon, sharpens the horizon views' answer
    assert result.refinement.weak and "horizon" in result.refinement.reason
    assert result.axis is not None
    horizon = model.estimate(small).vector
    if result.axis.axis == UP_AXIS:  # AxisUp agrees with the horizon views: they answer
        np.testing.assert_allclose(result.estimate.vector, horizon, atol=1e-9)
    assert sphere.angular_error_deg(result.vector, TILTS[2]) < 1.5
    exact = model.estimate(small, exact_views=True).vector
    assert sphere.angular_error_deg(exact, horizon) > 0.5  # the two view sets do differ
    room = tilted_room(0)
    result = estimate_upright(room, model, axis)
    assert result.refinement.refined
    small = model.model_input(room)
    single = model.estimate(small, augment=False).vector
    np.testing.assert_allclose(result.estimate.vector, single, atol=1e-9)
    exact = model.estimate(small, exact_views=True).vector
    assert sphere.angular_error_deg(exact, single) > 0.01  # not the exact views' prior


def underexposed(image: np.ndarray, seed: int) -> np.ndarray:
    """``image`` as the darkest capture of the ``dark`` condition (gain 0.2, gamma 2.5, noise
    sigma 5 levels)."""
    return underexpose(image, 0.2, 2.5, 5.0, np.random.default_rng(seed))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_dark_rooms_keep_their_vertical(seed):
    # Without the stretch of an underexposed line image, 3 of these 4 found no vertical; with
    # it the worst was 0.26 degrees.
    v = TILTS[seed]
    result = refine_upright(underexposed(tilted_room(seed), seed), perturb(v, 10.0, towards=seed))
    assert result.refined, result.reason
    assert sphere.angular_error_deg(result.vector, v) < 1.0


def test_only_an_underexposed_line_image_is_stretched():
    room = tilted_room(0)
    grey = cv2.cvtColor(room, cv2.COLOR_RGB2GRAY)
    np.testing.assert_array_equal(line_image(room).grey, grey)  # exposed well: as it is
    dark = line_image(underexposed(room, 0)).grey
    assert np.percentile(dark, 99.5) > 200 and dark.std() > 0.5 * grey.std()


def test_level_percentiles_and_stretch_levels():
    rng = np.random.default_rng(4)
    dark = np.clip(rng.normal(40.0, 12.0, (64, 128)), 0, 255).astype(np.uint8)
    lo, hi = np.percentile(dark, (0.5, 99.5))
    assert level_percentiles(dark) == pytest.approx((lo, hi), abs=1e-9)
    expected = np.clip((dark.astype(np.float64) - lo) * (255.0 / (hi - lo)) + 0.5, 0, 255)
    np.testing.assert_array_equal(stretch_levels(dark, lo, hi), expected.astype(np.uint8))
    flat = np.full((64, 128), 90, np.uint8)
    np.testing.assert_array_equal(stretch_levels(flat, 90.0, 90.0), flat)  # nothing to stretch


def test_the_line_views_in_parts_give_the_segments_of_all_views_and_the_same_answer():
    room = tilted_room(0)
    whole = detect_segments(room)
    parts = [detect_segments(room, views=part) for part in LINE_VIEW_PARTS]
    assert all(0 < len(part) < len(whole) for part in parts)
    joined = LineSegments.concatenate(parts)
    from_grey = detect_segments(line_image(room))  # what the engine passes to the parts
    for name in ("normals", "lengths", "midpoints"):
        np.testing.assert_array_equal(getattr(joined, name), getattr(whole, name))
        np.testing.assert_array_equal(getattr(from_grey, name), getattr(whole, name))
    model, axis = shipped_vectorup(), shipped_axisup()
    alone = estimate_upright(room, model, axis)
    with ThreadPoolExecutor(max_workers=2) as pool:
        pooled = estimate_upright(room, model, axis, pool=pool)
    np.testing.assert_array_equal(pooled.vector, alone.vector)
    assert pooled.confidence == alone.confidence


def test_a_batch_of_views_in_two_halves_gives_the_whole_batch_and_the_same_answer():
    model, axis = shipped_vectorup(), shipped_axisup()
    inputs = np.random.default_rng(3).integers(0, 256, (16, *model.input_hw, 3), np.uint8)
    clouds = cv2.GaussianBlur(np.random.default_rng(5).normal(128, 60, (256, 512)), (0, 0), 6)
    line_free = np.repeat(np.clip(clouds, 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    alone = estimate_upright(line_free, model, axis)
    with ThreadPoolExecutor(max_workers=2) as pool:
        for batch in (inputs, inputs[:7]):  # even and odd halves
            np.testing.assert_allclose(model.predict(batch, pool), model.predict(batch), atol=1e-6)
            np.testing.assert_allclose(axis.predict(batch, pool), axis.predict(batch), atol=1e-6)
        pooled = estimate_upright(line_free, model, axis, pool=pool)
    assert not pooled.refinement.refined  # the horizon views answered, in halves
    assert sphere.angular_error_deg(pooled.vector, alone.vector) < 1e-4
    assert pooled.confidence == pytest.approx(alone.confidence, abs=1e-6)


def test_combined_confidence_counts_the_cnn_only_as_far_as_it_agrees():
    assert combined_confidence(0.8, 0.5, 0.0) == pytest.approx(1.0 - 0.2 * 0.5)
    assert combined_confidence(0.8, 0.5, 5.0) == pytest.approx(1.0 - 0.6 * 0.5)
    # a CNN far off (the room frame search turned it over) adds next to nothing
    assert 0.5 <= combined_confidence(1.0, 0.5, 90.0) < 0.52
    assert combined_confidence(None, 0.5, 0.0) == 0.5
    assert combined_confidence(0.8, 0.0, 0.0) == pytest.approx(0.8)
