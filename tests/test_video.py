"""Levelling a 360 video end to end (``service.pipeline.video``) with the shipped models, on
synthetic videos made along a known trajectory (``service.evaluation.video``): the up track
against the truth, the output frames against the upright scene at the camera's own heading,
the format, frame rate, audio and spherical metadata kept."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np
import pytest

from service.errors import InputError
from service.evaluation import video as test_videos
from service.geometry import resample, sphere
from service.io import spherical, video
from service.io.spherical import SphericalVideo
from service.pipeline.engine import Engine
from service.pipeline.up_track import (
    Answer,
    KnownTrack,
    Motion,
    TrackSettings,
    answer_weight,
    fuse,
)
from service.pipeline.video import (
    CancelledError,
    FrameRotator,
    VideoOptions,
    level_video,
    read_input,
    unlevelled_notes,
)
from service.synthetic import generate
from tests.conftest import MODELS
from tests.test_mp4 import ffprobe_streams, packets

FPS = 15


@pytest.fixture(scope="module")
def engine():
    engine = Engine.load(MODELS, with_depth=False)
    yield engine
    engine.close()


@pytest.fixture(scope="module")
def room() -> np.ndarray:
    return generate(41, height=512, kind="indoor").rgb


@pytest.fixture(scope="module")
def tilted(tmp_path_factory, room) -> tuple[Path, test_videos.VideoTruth]:
    """2 s of a wobbling camera in a room, 512x256, two frames upside down, with audio."""
    rng = np.random.default_rng(11)
    trajectory = test_videos.random_trajectory(rng, 30.0)
    path = tmp_path_factory.mktemp("tilted") / "tilted.mp4"
    truth = test_videos.write_test_video(path, room, trajectory, 2.0, FPS, 256, 0.07, rng)
    assert truth.glitch.sum() == 2
    return path, truth


def upright_frames(room: np.ndarray, truth: test_videos.VideoTruth) -> list[np.ndarray]:
    """What each frame levelled should be: the upright room at the camera's heading."""
    times = np.arange(len(truth.up)) / FPS
    return [
        test_videos.frame_at(room, sphere.UP, h, (256, 512))
        for h in truth.trajectory.heading_rad(times)
    ]


def decoded(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def mean_difference(a: np.ndarray, b: np.ndarray) -> float:
    band = slice(32, -32)  # the poles' rows are stretched: measured on the rest
    return float(np.abs(a[band].astype(float) - b[band]).mean())


def test_a_tilted_video_is_levelled_along_its_true_track(engine, tilted, room, tmp_path):
    source, truth = tilted
    target = tmp_path / "levelled.mp4"
    result = level_video(source, target, engine)
    errors = sphere.angular_error_deg(result.track.vectors, truth.up)
    assert np.median(errors) < 1.0 and errors.max() < 3.0  # glitch frames included
    summary = result.track.summary()
    assert summary["skipped_frames"] == 2 and summary["levelled_frames"] == len(truth.up)
    assert "no spherical metadata: the 2:1 frames are taken as equirectangular" in result.notes
    # each levelled frame is the upright room at the camera's heading: levelled, not stabilised
    expected = upright_frames(room, truth)
    before, after = decoded(source), decoded(target)
    assert len(after) == len(before) == len(truth.up)
    for i in np.flatnonzero(~truth.glitch)[::4]:
        assert mean_difference(after[i], expected[i]) < 0.35 * mean_difference(
            before[i], expected[i]
        )
    # kept: size, frame rate, pixel format, frame count; the audio bit for bit; 360 metadata
    a, b = video.probe(source, video.VideoLimits()), video.probe(target, video.VideoLimits())
    assert (b.width, b.height, b.frame_rate, b.pixel_format, b.frames) == (
        a.width,
        a.height,
        a.frame_rate,
        a.pixel_format,
        a.frames,
    )
    assert packets(target, "audio") == packets(source, "audio")
    side = {
        d["side_data_type"]: d
        for s in ffprobe_streams(target)
        if s["codec_type"] == "video"
        for d in s.get("side_data_list", [])
    }
    assert side["Spherical Mapping"]["projection"] == "equirectangular"
    assert spherical.read_spherical(target).software.startswith("upright360")


def test_a_known_track_levels_without_an_estimate(engine, tilted, room, tmp_path):
    source, truth = tilted
    times = np.arange(len(truth.up)) / FPS
    target = tmp_path / "known.mp4"
    result = level_video(source, target, engine, known=KnownTrack(truth.up, times=times))
    assert result.track.source == "request" and result.track.summary()["key_frames"] == 0
    assert result.timings_s["estimate"] == 0.0
    expected, after = upright_frames(room, truth), decoded(target)
    i = int(np.flatnonzero(~truth.glitch)[3])
    assert mean_difference(after[i], expected[i]) < 4.0


def test_cancelling_leaves_no_file(engine, tilted, tmp_path):
    source, _ = tilted
    target = tmp_path / "cancelled.mp4"
    calls = []

    def cancelled() -> bool:
        calls.append(1)
        return len(calls) > 40  # during the second pass

    with pytest.raises(CancelledError):
        level_video(source, target, engine, cancelled=cancelled)
    assert list(tmp_path.iterdir()) == []


def small_video(path: Path, hw: tuple[int, int], frames: int = 3) -> Path:
    rng = np.random.default_rng(0)
    video.encode_frames(path, (rng.integers(0, 255, (*hw, 3), np.uint8) for _ in range(frames)), 10)
    return path


def test_inputs_that_are_not_one_equirectangular_sphere_are_refused(tmp_path):
    limits = video.VideoLimits()
    cases = {
        small_video(tmp_path / "wide.mp4", (96, 256)): "not_equirectangular",
        small_video(tmp_path / "tiny.mp4", (32, 64)): "video_too_small",
    }
    plain = small_video(tmp_path / "plain.mp4", (64, 128))
    for name in ("stereo", "partial"):  # top-bottom; a quarter cut each side
        target = tmp_path / f"{name}.mp4"
        spherical.write_spherical(plain, target, SphericalVideo())
        moov = spherical.mp4.read_moov(target)
        (entry,) = spherical.mp4.sample_entries(spherical.mp4.video_track(moov))
        boxes = spherical.v2_boxes(SphericalVideo())
        if name == "stereo":
            boxes[0].data = b"\0\0\0\0\x01"
        else:
            boxes[1].path("proj", "equi").data = b"\0\0\0\0" + bytes(8) + b"\x40\0\0\0" * 2
        entry.children = [c for c in entry.children if c.type not in ("st3d", "sv3d")] + boxes
        spherical.mp4.write_moov(target, tmp_path / f"{name}-2.mp4", moov)
        cases[tmp_path / f"{name}-2.mp4"] = "unsupported_projection"
    for path, code in cases.items():
        with pytest.raises(InputError) as caught:
            read_input(path, limits)
        assert caught.value.code == code, path.name
    _, found, notes = read_input(plain, limits)
    assert found is None and notes == [
        "no spherical metadata: the 2:1 frames are taken as equirectangular"
    ]


def test_a_pose_in_the_input_is_said_and_an_mkv_input_is_read(engine, tmp_path, room):
    frames = [resample.rotate(room, sphere.align_rotation([0.1, 0.05, 1.0]).T)[::2, ::2]] * 4
    plain = tmp_path / "plain.mp4"
    video.encode_frames(plain, frames, 10)
    posed = tmp_path / "posed.mp4"
    spherical.write_spherical(plain, posed, SphericalVideo(yaw_deg=20.0, pitch_deg=5.0))
    result = level_video(posed, tmp_path / "out.mp4", engine, VideoOptions())
    assert any("projection pose (pitch 5, roll 0)" in note for note in result.notes)
    written = spherical.read_spherical(tmp_path / "out.mp4")
    assert (written.yaw_deg, written.pitch_deg, written.roll_deg) == (20.0, 0.0, 0.0)
    mkv = tmp_path / "plain.mkv"
    video.encode_frames(mkv, frames, 10)
    result = level_video(mkv, tmp_path / "from-mkv.mp4", engine)
    assert result.info.container == "matroska" and result.track.levelled.all()
    assert spherical.read_spherical(tmp_path / "from-mkv.mp4").whole_sphere


def test_frames_left_as_they_are_are_said():
    count = 10
    moved = Motion(
        np.broadcast_to(np.eye(3), (count, 3, 3)).copy(),
        np.zeros(count, int),
        np.ones(count, bool),
        np.zeros(count, bool),
    )
    tilted = sphere.pitch_roll_to_vector(20.0, 0.0)
    answers = [Answer(0, tilted, answer_weight(0.3, True), 0.3, abstained=True)]
    track = fuse(np.arange(count) / 30.0, moved, answers, TrackSettings())
    assert unlevelled_notes(track, "upright") == [
        "10 of 10 frames left as they are: no usable answer (1 of 1 key-frame answers "
        "abstained under the upright prior (orientation=any acts on them))"
    ]
    answers = [Answer(0, tilted, answer_weight(0.3, False), 0.3)]
    assert (
        unlevelled_notes(fuse(np.arange(count) / 30.0, moved, answers, TrackSettings()), "upright")
        == []
    )


def test_rotation_maps_are_reused_while_the_rotation_barely_moves(room):
    rotate = FrameRotator(threads=1, reuse_deg=0.05)
    planes = [room[:, :, 0].copy(), room[::2, ::2, 1].copy()]  # a luma and a chroma size
    first = sphere.align_rotation(sphere.pitch_roll_to_vector(10.0, 5.0))
    near = sphere.align_rotation(sphere.pitch_roll_to_vector(10.03, 5.0))  # 0.03 deg away
    far = sphere.align_rotation(sphere.pitch_roll_to_vector(10.5, 5.0))
    out = rotate(planes, first)
    np.testing.assert_array_equal(out[0], resample.rotate(planes[0], first))
    np.testing.assert_array_equal(out[1], resample.rotate(planes[1], first))
    rotate(planes, near)
    assert rotate.made == 1  # the same maps: at most 0.05 degrees off
    out = rotate(planes, far)
    assert rotate.made == 2
    np.testing.assert_array_equal(out[0], resample.rotate(planes[0], far))
