"""Video files through PyAV (``service.io.video``): the header checked against the limits, frames
handed over as planes and made again exactly, the output's frame rate, size, pixel format and
timestamps kept, the audio packets copied bit for bit; hostile files get their codes."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest

from service.errors import InputError
from service.io import spherical, video
from service.io.video import EncodeOptions, VideoLimits, VideoReader, VideoWriter
from tests.hostile_video import zero_frames
from tests.test_mp4 import ffprobe_streams, packets, sound

LIMITS = VideoLimits()


def noise_frames(count: int, hw: tuple[int, int], seed: int = 0):
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 255, (*hw, 3), np.uint8)
    for i in range(count):
        yield np.roll(base, 3 * i, axis=1)


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("video") / "clip.mp4"
    rng = np.random.default_rng(1)
    video.encode_frames(path, noise_frames(15, (64, 128)), 25, sound(0.6, rng))
    return path


def test_probe_reads_the_header(clip):
    info = video.probe(clip, LIMITS)
    assert (info.container, info.codec, info.width, info.height) == ("mp4", "h264", 128, 64)
    assert info.pixel_format == "yuv420p" and info.frame_rate == Fraction(25)
    assert info.frames == 15 and info.duration_s == pytest.approx(0.6, abs=0.05)
    (audio,) = info.audio
    assert (audio.codec, audio.sample_rate, audio.channels) == ("aac", 48000, 2)


@pytest.mark.parametrize(
    "limits, code",
    [
        (VideoLimits(max_width=100), "video_too_large"),
        (VideoLimits(max_height=32), "video_too_large"),
        (VideoLimits(max_seconds=0.3), "video_too_long"),
        (VideoLimits(max_frames=10), "video_too_long"),
    ],
)
def test_limits_refuse_before_decoding(clip, limits, code):
    with pytest.raises(InputError) as caught:
        video.probe(clip, limits)
    assert caught.value.code == code


def test_a_lying_frame_count_is_caught_while_decoding(clip):
    # the header says 15 frames; a limit of 16 passes the probe, one of 14 stops the decode
    with VideoReader(clip, VideoLimits(max_frames=16)) as reader:
        assert sum(1 for _ in reader.frames()) == 15
    with pytest.raises(InputError, match="frames"):
        VideoReader(clip, VideoLimits(max_frames=14))


@pytest.mark.parametrize("name", ["yuv420p", "nv12", "yuv420p10le", "yuv444p", "gbrp", "gray"])
def test_planes_round_trip_exactly(name):
    rng = np.random.default_rng(5)
    source = av.VideoFrame.from_ndarray(rng.integers(0, 255, (32, 64, 3), np.uint8), "rgb24")
    frame = source.reformat(format=name)
    frame.pts = 7
    planes = video.planes(frame)
    assert all(p.dtype == (np.uint16 if "10" in name else np.uint8) for p in planes)
    if name == "nv12":
        assert planes[1].shape == (16, 32, 2)  # U and V interleaved: one plane of 2 channels
    again = video.frame_from_planes([p.copy() for p in planes], frame, name)
    assert again.pts == 7 and again.format.name == name
    for a, b in zip(video.planes(again), planes, strict=True):
        np.testing.assert_array_equal(a, b)


def test_packed_formats_are_not_taken_as_planes():
    assert video.planar("yuv420p") and video.planar("nv12") and video.planar("rgb24")
    assert not video.planar("yuyv422") and not video.planar("pal8")


def _copy(source: Path, target: Path, options: EncodeOptions) -> list[str]:
    with VideoReader(source, LIMITS) as reader, VideoWriter(target, reader, options) as writer:
        for kind, item in reader.frames_and_audio():
            if kind == "audio":
                writer.copy(item)
            else:
                planes = video.planes(item)
                writer.write(video.frame_from_planes(planes, item, item.format.name))
    return writer.notes


@pytest.mark.parametrize("codec", ["h264", "h265"])
def test_the_output_keeps_rate_size_format_timestamps_and_audio(clip, tmp_path, codec):
    target = tmp_path / f"out-{codec}.mp4"
    assert _copy(clip, target, EncodeOptions(codec)) == []
    info = video.probe(target, LIMITS)
    assert (info.width, info.height, info.pixel_format) == (128, 64, "yuv420p")
    assert info.frame_rate == Fraction(25) and info.frames == 15
    assert info.codec == {"h264": "h264", "h265": "hevc"}[codec]
    assert packets(target, "audio") == packets(clip, "audio")  # bit for bit, same times
    with av.open(str(clip)) as a, av.open(str(target)) as b:
        times_in = [f.time for f in a.decode(video=0)]
        times_out = [f.time for f in b.decode(video=0)]
    assert times_out == pytest.approx(times_in)
    tags = {s["codec_type"]: s.get("codec_tag_string") for s in ffprobe_streams(target)}
    assert tags["video"] == {"h264": "avc1", "h265": "hvc1"}[codec]


def test_ten_bit_video_stays_ten_bit(tmp_path):
    source, target = tmp_path / "deep.mp4", tmp_path / "deep-out.mp4"
    video.encode_frames(source, noise_frames(4, (64, 128)), 10, pixel_format="yuv420p10le")
    assert _copy(source, target, EncodeOptions()) == []
    assert video.probe(target, LIMITS).pixel_format == "yuv420p10le"


def test_a_pixel_format_the_encoder_cannot_write_is_said(tmp_path):
    source, target = tmp_path / "gbr.mkv", tmp_path / "gbr-out.mp4"
    frames = noise_frames(3, (64, 128))
    video.encode_frames(source, frames, 10, pixel_format="gbrp", codec="libx265")
    notes = _copy(source, target, EncodeOptions("h264"))
    assert notes == ["pixel format gbrp written as yuv420p (the h264 encoder cannot write it)"]
    assert video.probe(target, LIMITS).pixel_format in ("yuv420p", "yuvj420p")  # full range


def test_hostile_and_odd_files_get_their_codes(tmp_path, clip):
    cases = {}
    still = tmp_path / "still.png"
    still.write_bytes(Path("docs/page.png").read_bytes())
    cases[still] = "unsupported_format"
    text = tmp_path / "text.mp4"
    text.write_bytes(b"not a video " * 100)
    cases[text] = "corrupt_video"
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(clip.read_bytes()[:-400])  # the moov, at the end, cut off
    cases[cut] = "corrupt_video"
    sound = tmp_path / "sound.m4a"
    with av.open(str(sound), "w", format="mp4") as out:
        stream = out.add_stream("aac", rate=48000)
        frame = av.AudioFrame.from_ndarray(np.zeros((1, 1024), np.float32), "fltp", "mono")
        frame.sample_rate = 48000
        for packet in [*stream.encode(frame), *stream.encode()]:
            out.mux(packet)
    cases[sound] = "no_video"
    nothing = tmp_path / "nothing.mp4"
    with av.open(str(nothing), "w") as out:  # the muxer writes no track for a stream unused
        stream = out.add_stream("libx264", rate=25)
        stream.width, stream.height = 128, 64
        out.start_encoding()
    cases[nothing] = "no_video"
    cases[zero_frames(clip, tmp_path / "zero.mp4")] = "empty_video"
    for path, code in cases.items():
        with pytest.raises(InputError) as caught:
            video.probe(path, LIMITS)
        assert caught.value.code == code, path.name


def test_a_file_cut_inside_its_media_fails_while_decoding(tmp_path):
    whole, cut = tmp_path / "whole.mp4", tmp_path / "cut.mp4"
    video.encode_frames(whole, noise_frames(40, (64, 128), 2), 25)
    spherical.write_spherical(whole, cut, spherical.SphericalVideo())  # moov first
    data = cut.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    video.probe(cut, LIMITS)  # the header is whole
    with pytest.raises(InputError) as caught, VideoReader(cut, LIMITS) as reader:
        for _ in reader.frames():
            pass
    assert caught.value.code == "corrupt_video"
