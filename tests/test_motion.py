"""Motion on the sphere (``service.geometry.motion``) and reusable rotation maps: checked
against rotations made by hand and frames rotated by the rotation core."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.geometry import motion, resample, sphere
from service.geometry.motion import FrameTracker, TrackerSettings
from service.io import pixels
from service.synthetic import generate


def random_rotation(rng: np.random.Generator, max_deg: float = 180.0) -> np.ndarray:
    axis = rng.normal(size=3)
    return sphere.axis_angle_matrix(axis, math.radians(rng.uniform(0, max_deg)))


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    return motion.rotation_angle_deg(a @ b.T)


def test_kabsch_recovers_a_rotation_from_pairs_of_directions():
    rng = np.random.default_rng(0)
    for _ in range(10):
        truth = random_rotation(rng)
        a = sphere.fibonacci_upright_vectors(30)
        found = motion.kabsch(a, a @ truth.T)
        assert angle_between(found, truth) < 1e-6
    stack = np.stack([random_rotation(rng) for _ in range(4)])
    a = sphere.fibonacci_upright_vectors(5)
    b = np.einsum("kij,nj->kni", stack, a)
    found = motion.kabsch(np.broadcast_to(a, b.shape), b)
    assert max(angle_between(f, t) for f, t in zip(found, stack, strict=True)) < 1e-6


def test_rotation_log_and_interpolation_follow_the_axis_and_angle():
    axis = sphere.as_unit_vector([1.0, 2.0, -0.5])
    for degrees in (0.001, 1.0, 90.0, 179.0, 180.0):
        rotation = sphere.axis_angle_matrix(axis, math.radians(degrees))
        log = motion.rotation_log(rotation)
        assert np.linalg.norm(log) == pytest.approx(math.radians(degrees), abs=1e-7)
        if degrees < 180.0:
            np.testing.assert_allclose(log / np.linalg.norm(log), axis, atol=1e-6)
        else:  # a half turn about either direction of the axis is the same rotation
            assert abs(abs(log / np.linalg.norm(log) @ axis) - 1.0) < 1e-6
    start = random_rotation(np.random.default_rng(1))
    turn = sphere.axis_angle_matrix(axis, math.radians(60.0))
    relative = motion.rotation_log((turn @ start) @ start.T)  # from start to turn @ start
    halfway = motion.rotation_exp(0.5 * relative) @ start
    assert angle_between(halfway, sphere.axis_angle_matrix(axis, math.radians(30)) @ start) < 1e-6
    assert angle_between(motion.rotation_exp(relative) @ start, turn @ start) < 1e-6


def test_slerp_moves_along_the_great_circle_at_a_steady_rate():
    a = sphere.as_unit_vector([1.0, 0.0, 0.0])
    b = sphere.as_unit_vector([math.cos(2.0), math.sin(2.0), 0.0])  # 114.6 degrees apart
    path = motion.slerp(a, b, np.linspace(0, 1, 11))
    np.testing.assert_allclose(np.linalg.norm(path, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(path[:, 2], 0.0, atol=1e-12)  # on the circle through a and b
    steps = sphere.angular_error_deg(path[1:], path[:-1])
    np.testing.assert_allclose(steps, math.degrees(2.0) / 10, atol=1e-9)
    # per component, the midpoint would be off the sphere and off the halfway angle's place
    lerp = 0.5 * (a + b)
    assert abs(np.linalg.norm(lerp) - 1.0) > 0.1
    flipped = motion.slerp(a, -a, np.array([0.5]))[0]
    assert abs(flipped @ a) < 1e-9  # antipodes: a quarter turn at the half way


def test_the_robust_mean_ignores_flipped_and_far_answers():
    rng = np.random.default_rng(4)
    truth = sphere.pitch_roll_to_vector(12.0, -7.0)
    good = [sphere.as_unit_vector(truth + rng.normal(0, math.radians(0.3), 3)) for _ in range(14)]
    bad = [-truth] * 3 + [sphere.pitch_roll_to_vector(50.0, 30.0)] * 3
    vectors = np.array(good + bad)
    weights = np.ones(len(vectors))
    mean, final = motion.robust_mean(vectors, weights, 2.0)
    assert sphere.angular_error_deg(mean, truth) < 0.3
    assert final[len(good) :].max() < 0.01 * final[: len(good)].min()
    plain = vectors.sum(axis=0) / np.linalg.norm(vectors.sum(axis=0))
    assert sphere.angular_error_deg(plain, truth) > 5.0  # what the robust mean avoids
    none, zeros = motion.robust_mean(vectors, np.zeros(len(vectors)), 2.0)
    assert none is None and not zeros.any()


@pytest.fixture(scope="module")
def room() -> np.ndarray:
    return generate(21, height=256, kind="indoor").rgb


def grey(image: np.ndarray, height: int = 128) -> np.ndarray:
    small = pixels.resize_image(image, (height, 2 * height))
    return (small.astype(float) @ [0.299, 0.587, 0.114]).astype(np.uint8)


def test_the_tracker_finds_the_rotation_between_frames(room):
    tracker = FrameTracker(TrackerSettings(height=128))
    rng = np.random.default_rng(7)
    first = random_rotation(rng, 20.0)
    before = tracker.padded(grey(resample.rotate(room, first)))
    points = tracker.features(before)
    for _ in range(6):
        step = random_rotation(rng, 4.0)  # frame to frame, a fast hand
        after = tracker.padded(grey(resample.rotate(room, step @ first)))
        link = tracker.link(before, points, after)
        assert link is not None and link.inliers >= tracker.settings.min_inliers
        assert angle_between(link.rotation, step) < 0.15  # at 256 columns, 1.4 deg per pixel
    # across the seam: half the width's features move over it with a yaw of 40 degrees
    yaw = sphere.yaw_matrix(math.radians(40.0))
    after = tracker.padded(grey(resample.rotate(room, yaw @ first)))
    assert angle_between(tracker.link(before, points, after).rotation, yaw) < 0.15


def test_the_tracker_refuses_frames_that_do_not_follow(room):
    tracker = FrameTracker(TrackerSettings(height=128))
    before = tracker.padded(grey(room))
    points = tracker.features(before)
    flipped = tracker.padded(grey(resample.rotate(room, np.diag([1.0, -1.0, -1.0]))))
    assert tracker.link(before, points, flipped) is None
    other = tracker.padded(grey(generate(22, height=256, kind="indoor").rgb))
    assert tracker.link(before, points, other) is None
    blank = np.full((128, 256), 90, np.uint8)
    assert len(tracker.features(tracker.padded(blank))) == 0
    assert tracker.link(before, points, tracker.padded(blank)) is None


def test_rotation_maps_rotate_as_the_core_does_for_any_plane_size(room):
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(14.0, -9.0))
    maps = resample.rotation_maps(rotation, room.shape[:2])
    expected = resample.rotate(room, rotation)
    np.testing.assert_array_equal(maps.apply(room), expected)
    # a plane subsampled in longitude only (4:2:2 chroma) samples the same sphere
    half = room[:, ::2, 0].copy()
    plane = resample.rotation_maps(rotation, half.shape).apply(half)
    reference = expected[:, ::2, 0].astype(float)
    inside = slice(20, -20)  # away from the poles' stretched rows
    assert np.abs(plane[inside] - reference[inside]).mean() < 6.0
    deep = (room.astype(np.uint16) * 257)[:, :, :2].copy()  # 16-bit, two channels (NV12's UV)
    out = maps.apply(deep)
    assert out.dtype == np.uint16 and out.shape == deep.shape
    assert np.abs(out.astype(float) / 257 - expected[:, :, :2]).max() <= 1.0
    with pytest.raises(ValueError, match="rotate"):
        maps.apply(half)
