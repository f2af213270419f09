"""The up vector in time (``service.pipeline.up_track``): frames chained by the real tracker
(glitches bridged, cuts and blank runs found), key frames scheduled, answers fused robustly on
the sphere, and the track written and read back as a known track; truth from the trajectory
the frames were made along."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.errors import InputError
from service.geometry import motion, resample, sphere
from service.geometry.motion import FrameTracker, TrackerSettings
from service.pipeline.up_track import (
    Answer,
    KeySchedule,
    KnownTrack,
    Motion,
    MotionChain,
    TrackSettings,
    answer_weight,
    fuse,
    read_known_track,
    track_csv,
    track_json,
)
from service.synthetic import generate
from tests.test_motion import grey

FLIP = np.diag([1.0, -1.0, -1.0])


def wobble(count: int, fps: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """Up vectors (n, 3) of a camera tilted ~15 degrees, wobbling 3 degrees at 2 Hz, and
    its poses (n, 3, 3): frame t is rotate(upright, poses[t].T)."""
    t = np.arange(count) / fps
    pitch = 10.0 + 3.0 * np.sin(2 * math.pi * 2.0 * t)
    roll = -8.0 + 3.0 * np.cos(2 * math.pi * 2.0 * t + 0.4)
    up = np.array([sphere.pitch_roll_to_vector(p, r) for p, r in zip(pitch, roll, strict=True)])
    poses = np.array(
        [sphere.yaw_matrix(0.01 * i) @ sphere.align_rotation(v) for i, v in enumerate(up)]
    )
    return up, poses


@pytest.fixture(scope="module")
def rooms() -> tuple[np.ndarray, np.ndarray]:
    return generate(31, height=256).rgb, generate(32, height=256).rgb


def chain_of(frames: list[np.ndarray], max_gap: int = 3) -> tuple[MotionChain, list[str]]:
    chain = MotionChain(FrameTracker(TrackerSettings(height=128)), max_gap)
    return chain, [chain.add(None if f is None else grey(f)) for f in frames]


def test_a_glitch_is_bridged_and_the_chain_follows_the_motion(rooms):
    up, poses = wobble(12)
    frames = [resample.rotate(rooms[0], p.T) for p in poses]
    frames[5] = resample.rotate(frames[5], FLIP)  # one frame upside down
    chain, statuses = chain_of(frames)
    assert statuses[0] == "start" and statuses[5] == "loose" and statuses[6] == "linked"
    moved = chain.finish()
    assert (moved.segments == 0).all() and moved.tracked.all()
    assert np.flatnonzero(moved.skipped).tolist() == [5]
    errors = [sphere.angular_error_deg(moved.rotations[t] @ up[0], up[t]) for t in range(12)]
    # G_t v_0 is the true up vector of frame t (128 rows: 1.4 degrees a pixel), the glitch's
    # too: bridged along the motion's curve (a geodesic between its neighbours is 0.3 off)
    assert max(errors) < 0.4 and abs(errors[5] - (errors[4] + errors[6]) / 2) < 0.1


def test_a_cut_starts_a_new_segment_and_blank_frames_are_untracked(rooms):
    _, poses = wobble(14)
    frames = [resample.rotate(rooms[0], p.T) for p in poses[:5]]
    frames += [resample.rotate(rooms[1], p.T) for p in poses[5:11]]
    frames += [np.full_like(rooms[0], 80)] * 3
    chain, statuses = chain_of(frames)
    assert statuses[5] == "loose" and "takeover" in statuses[6:11]
    moved = chain.finish()
    assert moved.segments[:5].tolist() == [0] * 5
    assert len(set(moved.segments[5:11])) == 1 and moved.segments[5] == 1
    assert moved.tracked[:11].all() and not moved.tracked[11:].any()
    assert moved.segments[11] == 2
    np.testing.assert_array_equal(moved.rotations[11:], np.broadcast_to(np.eye(3), (3, 3, 3)))


def test_key_frames_come_every_k_frames_and_sooner_where_the_camera_turns(rooms):
    settings = TrackSettings(key_interval=6, key_motion_deg=8.0, min_key_spacing=2)
    turn = np.array([sphere.axis_angle_matrix([1, 0, 0], math.radians(3.0 * i)) for i in range(12)])
    slow = [resample.rotate(rooms[0], sphere.align_rotation([0, 0, 1])) for _ in range(13)]
    fast = [resample.rotate(rooms[0], p.T) for p in turn]
    for frames, expected in ((slow, [0, 6, 12]), (fast, [0, 3, 6, 9])):
        chain = MotionChain(FrameTracker(TrackerSettings(height=128)), 3)
        schedule, keys, previous = KeySchedule(settings), [], None
        for i, frame in enumerate(frames):
            status = chain.add(grey(frame))
            if schedule.wanted(i, status, chain, previous):
                keys.append(i)
            previous = status
        assert keys == expected


def still_motion(count: int, segments: np.ndarray | None = None) -> Motion:
    return Motion(
        np.broadcast_to(np.eye(3), (count, 3, 3)).copy(),
        np.zeros(count, int) if segments is None else segments,
        np.ones(count, bool),
        np.zeros(count, bool),
    )


def test_fusion_follows_the_motion_and_rejects_flipped_and_far_answers():
    count = 90
    up, poses = wobble(count)
    rotations = np.array([p.T @ poses[0] for p in poses])  # frame 0's directions to frame t's
    moved = Motion(rotations, np.zeros(count, int), np.ones(count, bool), np.zeros(count, bool))
    rng = np.random.default_rng(3)
    answers = []
    for k in range(0, count, 6):
        noisy = sphere.as_unit_vector(up[k] + rng.normal(0, math.radians(0.4), 3))
        answers.append(Answer(k, noisy, answer_weight(0.95, False), 0.95))
    answers[3].vector = -up[18]  # flipped
    answers[7].vector = sphere.pitch_roll_to_vector(45.0, 20.0)  # off by tens of degrees
    answers[9] = Answer(54, -up[54], answer_weight(0.2, True), 0.2, abstained=True)
    times = np.arange(count) / 30.0
    track = fuse(times, moved, answers, TrackSettings())
    errors = sphere.angular_error_deg(track.vectors, up)
    assert np.median(errors) < 0.3 and errors.max() < 0.8
    assert [a.frame for a in track.answers if a.rejected] == [18, 42, 54]
    summary = track.summary()
    assert summary["abstained"] == 1 and summary["rejected"] == 2 and summary["key_frames"] == 15
    assert summary["largest_correction"]["tilt_deg"] == pytest.approx(
        float(sphere.angular_error_deg(up, sphere.UP).max()), abs=0.8
    )


def test_between_key_frames_the_track_runs_along_the_great_circle():
    a, b = sphere.pitch_roll_to_vector(0.0, -20.0), sphere.pitch_roll_to_vector(0.0, 20.0)
    answers = [Answer(0, a, 1.0), Answer(10, b, 1.0)]
    settings = TrackSettings(untracked_smoothing_s=0.01)
    moved = still_motion(11)
    moved.tracked[:] = False
    track = fuse(np.arange(11) / 10.0, moved, answers, settings)
    expected = motion.slerp(a, b, np.arange(11) / 10.0)
    np.testing.assert_allclose(track.vectors, expected, atol=1e-9)
    assert abs(track.vectors[5] @ sphere.UP - 1.0) < 1e-9  # halfway: level, on the sphere


def test_a_segment_without_a_usable_answer_is_left_as_it_is():
    moved = still_motion(20, np.repeat([0, 1], 10))
    v = sphere.pitch_roll_to_vector(5.0, 5.0)
    answers = [Answer(2, v, 1.0), Answer(12, v, 0.0, 0.1, abstained=True)]
    track = fuse(np.arange(20) / 30.0, moved, answers, TrackSettings())
    assert track.levelled[:10].all() and not track.levelled[10:].any()
    assert track.rotation(15) is None
    np.testing.assert_allclose(track.rotation(3) @ v, sphere.UP, atol=1e-9)


def test_the_track_csv_reads_back_as_a_known_track():
    count = 40
    up, _ = wobble(count)
    answers = [Answer(k, up[k], 1.0, 0.9) for k in range(0, count, 5)]
    times = np.arange(count) / 30.0
    track = fuse(times, still_motion(count), answers, TrackSettings(smoothing_s=0.01))
    text = track_csv(track)
    header = text.splitlines()[0].split(",")
    assert header[:5] == ["frame", "time_s", "x", "y", "z"]
    known = read_known_track(text)
    np.testing.assert_allclose(known.at(times), track.vectors, atol=1e-6)
    again = known.track(times)
    assert again.source == "request" and again.summary()["key_frames"] == 0
    document = track_json(track)
    assert len(document["frames"]) == count and len(document["key_frames"]) == 8
    assert document["frames"][3]["upright"] == pytest.approx(list(track.vectors[3]))


def test_a_known_track_by_time_or_by_angles_is_interpolated_on_the_sphere():
    text = "time_s,pitch_deg,roll_deg\n0.0,0,-10\n1.0,0,10\n"
    known = read_known_track(text)
    at = known.at(np.array([0.0, 0.5, 1.0, 2.0]))
    np.testing.assert_allclose(at[1], sphere.UP, atol=1e-9)
    np.testing.assert_allclose(at[3], at[2])  # held beyond its end
    frames = read_known_track("frame,x,y,z\n0,0,0,1\n4,1,0,1\n")
    mid = frames.at(np.arange(5) / 30.0)[2]
    assert sphere.angular_error_deg(mid, sphere.pitch_roll_to_vector(22.5, 0.0)) < 1e-6
    assert isinstance(frames, KnownTrack) and frames.frames is not None


@pytest.mark.parametrize(
    "text, message",
    [
        ("a,b,c\n1,2,3\n", "'frame' or a 'time_s'"),
        ("frame,q\n0,1\n", "x, y, z"),
        ("frame,x,y,z\n0,0,0,0\n", "line 2"),
        ("frame,x,y,z\n0,0,0,1\n0,0,0,1\n", "increase"),
        ("time_s,x,y,z\nnan,0,0,1\n", "finite"),
        ("frame,x,y,z\n0,abc,0,1\n", "line 2"),
        ("frame,x,y,z\n", "no rows"),
    ],
)
def test_a_bad_known_track_is_refused(text, message):
    with pytest.raises(InputError, match=message) as caught:
        read_known_track(text)
    assert caught.value.code == "invalid_track"
