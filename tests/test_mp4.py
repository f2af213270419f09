"""MP4 boxes and spherical video metadata: written after muxing, read back by our reader and by
ffprobe (Debian's ffmpeg, installed by .ci/run), the media bytes untouched; hostile boxes are
refused with ``Mp4Error``, never another exception."""

from __future__ import annotations

import contextlib
import json
import shutil
import struct
import subprocess
from pathlib import Path

import av
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.io import mp4, spherical, video
from service.io.mp4 import Box, Mp4Error
from service.io.spherical import SphericalVideo


def ffprobe_streams(path: Path) -> list[dict]:
    assert shutil.which("ffprobe"), "the video tests need ffprobe (Debian's ffmpeg, see .ci/run)"
    out = subprocess.run(
        ["ffprobe", "-v", "error", "-show_streams", "-of", "json", str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)["streams"]


def sound(seconds: float, rng: np.random.Generator) -> np.ndarray:
    """Stereo noise, (2, n) float32 at the encoder's rate."""
    return rng.normal(0.0, 0.1, (2, round(seconds * video.AUDIO_RATE))).astype(np.float32)


def packets(path: Path, kind: str) -> list[tuple[int | None, bytes]]:
    """Every packet of the first stream of ``kind``: (pts, bytes)."""
    with av.open(str(path)) as container:
        stream = getattr(container.streams, kind)[0]
        return [(p.pts, bytes(p)) for p in container.demux(stream) if p.size]


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> Path:
    """A small MP4 as PyAV muxes it: H.264 and AAC, its moov after the media."""
    path = tmp_path_factory.mktemp("mp4") / "plain.mp4"
    rng = np.random.default_rng(3)
    frames = (rng.integers(0, 255, (64, 128, 3), np.uint8) for _ in range(12))
    video.encode_frames(path, frames, 12, sound(1.0, rng))
    return path


def test_a_muxed_file_has_its_video_track_and_sample_entry(plain):
    with open(plain, "rb") as handle:
        kinds = [b.type for b in mp4.top_boxes(handle)]
    assert kinds[0] == "ftyp" and kinds.index("mdat") < kinds.index("moov")
    moov = mp4.read_moov(plain)
    trak = mp4.video_track(moov)
    assert trak is not None and mp4.handler(trak) == "vide"
    (entry,) = mp4.sample_entries(trak)
    assert entry.type == "avc1" and entry.child("avcC") is not None
    width, height = struct.unpack_from(">HH", entry.prefix, 24)  # the entry's own fields
    assert (width, height) == (128, 64)
    assert spherical.read_spherical(plain) is None


def test_unchanged_boxes_are_written_back_byte_for_byte(plain):
    with open(plain, "rb") as handle:
        moov_box = next(b for b in mp4.top_boxes(handle) if b.type == "moov")
        handle.seek(moov_box.offset)
        original = handle.read(moov_box.size)
    assert mp4.read_moov(plain).to_bytes() == original


def test_spherical_metadata_is_written_and_read_back_and_the_media_kept(plain, tmp_path):
    target = tmp_path / "sphere.mp4"
    meta = SphericalVideo(yaw_deg=-42.25, software="upright360 test")
    spherical.write_spherical(plain, target, meta)
    with open(target, "rb") as handle:
        kinds = [b.type for b in mp4.top_boxes(handle)]
    assert kinds[:2] == ["ftyp", "moov"]  # moov first: the file plays while it downloads
    found = spherical.read_spherical(target)
    assert found == SphericalVideo(yaw_deg=-42.25, version="v2", software="upright360 test")
    assert found.whole_sphere
    # the chunk offsets moved with the media: every packet decodes to the same bytes
    assert packets(target, "video") == packets(plain, "video")
    assert packets(target, "audio") == packets(plain, "audio")
    # V1's XMP is there too, for older players
    trak = mp4.video_track(mp4.read_moov(target))
    v1 = [c for c in trak.children if c.type == "uuid" and c.usertype == spherical.V1_UUID]
    assert len(v1) == 1 and b"<GSpherical:Spherical>true" in v1[0].data


def test_ffprobe_reads_the_spherical_mapping(plain, tmp_path):
    target = tmp_path / "sphere.mp4"
    spherical.write_spherical(plain, target, SphericalVideo(yaw_deg=30.0))
    video = next(s for s in ffprobe_streams(target) if s["codec_type"] == "video")
    side = {d["side_data_type"]: d for d in video.get("side_data_list", [])}
    assert side["Spherical Mapping"]["projection"] == "equirectangular"
    assert side["Spherical Mapping"]["yaw"] == 30
    assert side["Spherical Mapping"]["pitch"] == 0 and side["Spherical Mapping"]["roll"] == 0
    assert side["Stereo 3D"]["type"] == "2D"
    assert "Spherical Mapping" not in json.dumps(ffprobe_streams(plain))


def test_writing_twice_replaces_the_boxes(plain, tmp_path):
    once, twice = tmp_path / "once.mp4", tmp_path / "twice.mp4"
    spherical.write_spherical(plain, once, SphericalVideo(yaw_deg=10.0))
    spherical.write_spherical(once, twice, SphericalVideo(yaw_deg=-5.0))
    (entry,) = mp4.sample_entries(mp4.video_track(mp4.read_moov(twice)))
    assert [c.type for c in entry.children].count("sv3d") == 1
    assert spherical.read_spherical(twice).yaw_deg == -5.0
    assert packets(twice, "video") == packets(plain, "video")


def _with_entry_boxes(source: Path, target: Path, boxes: list[Box], trak_boxes=()) -> None:
    moov = mp4.read_moov(source)
    trak = mp4.video_track(moov)
    for entry in mp4.sample_entries(trak):
        entry.children = [*entry.children, *boxes]
    trak.children = [*trak.children, *trak_boxes]
    mp4.write_moov(source, target, moov)


def test_v1_xmp_is_read_where_there_is_no_v2(plain, tmp_path):
    target = tmp_path / "v1.mp4"
    _with_entry_boxes(plain, target, [], [spherical.v1_box(SphericalVideo(software="a < b"))])
    found = spherical.read_spherical(target)
    assert found.version == "v1" and found.whole_sphere and found.software == "a < b"


def test_stereo_cubemap_and_partial_videos_are_told_apart(plain, tmp_path):
    full = b"\0\0\0\0"
    cubemap = mp4.container(
        "sv3d",
        [
            mp4.leaf("svhd", full + b"cam\0"),
            mp4.container(
                "proj",
                [mp4.leaf("prhd", full + bytes(12)), mp4.leaf("cbmp", full + bytes(8))],
            ),
        ],
    )
    target = tmp_path / "cube.mp4"
    _with_entry_boxes(plain, target, [mp4.leaf("st3d", full + b"\x01"), cubemap])
    found = spherical.read_spherical(target)
    assert (found.projection, found.stereo, found.software) == ("cubemap", "top-bottom", "cam")
    assert not found.whole_sphere
    partial = spherical.v2_boxes(SphericalVideo(pitch_deg=1.5, roll_deg=-2.0))
    equi = partial[1].path("proj", "equi")
    equi.data = full + struct.pack(">4I", 0, 0, 1 << 30, 1 << 30)  # a quarter cut each side
    target = tmp_path / "partial.mp4"
    _with_entry_boxes(plain, target, partial)
    found = spherical.read_spherical(target)
    assert found.bounds == (0.0, 0.0, 0.25, 0.25) and not found.whole_sphere
    assert (found.pitch_deg, found.roll_deg) == (1.5, -2.0)


def test_chunk_offsets_past_4_gib_become_co64():
    stco = mp4.leaf("stco", b"\0\0\0\0" + struct.pack(">I3I", 3, 100, 200, 300))
    moov = mp4.container("moov", [mp4.container("trak", [stco])])
    # the media box that held them (old bytes 50-400) now starts past 4 GiB
    mp4._move_offsets(moov, [(50, 400, (1 << 32) + 10)])
    assert stco.type == "co64"
    (count,) = struct.unpack_from(">I", stco.data, 4)
    moved = struct.unpack_from(">3Q", stco.data, 8)
    assert count == 3 and moved == tuple((1 << 32) + 10 + o - 50 for o in (100, 200, 300))
    with pytest.raises(Mp4Error, match="outside"):
        mp4._move_offsets(moov, [(0, 10, 0)])


@pytest.mark.parametrize(
    "data, message",
    [
        (struct.pack(">I4s", 100, b"moov") + bytes(20), "beyond its parent"),
        (struct.pack(">I4s", 4, b"free"), "beyond its parent"),
        (struct.pack(">I4sQ", 1, b"moov", 1 << 40), "beyond its parent"),
        (struct.pack(">I4s", 16, b"uuid") + bytes(8), "user type"),
        (struct.pack(">I4s", 8, b"stsd"), "stsd is too short"),
    ],
    ids=["past-the-end", "too-small", "huge-64-bit", "short-uuid", "short-stsd"],
)
def test_hostile_boxes_are_refused(data, message):
    with pytest.raises(Mp4Error, match=message):
        mp4.parse_boxes(data)


def test_boxes_nested_without_end_are_refused():
    box = b""
    for _ in range(40):
        box = struct.pack(">I4s", 8 + len(box), b"trak") + box
    with pytest.raises(Mp4Error, match="deeper"):
        mp4.parse_boxes(box)


def test_a_file_without_moov_is_refused(tmp_path, plain):
    cut = tmp_path / "cut.mp4"
    data = plain.read_bytes()
    with open(plain, "rb") as handle:
        moov = next(b for b in mp4.top_boxes(handle) if b.type == "moov")
    cut.write_bytes(data[: moov.offset + 20])  # the moov cut off
    with pytest.raises(Mp4Error, match="past the end"):
        spherical.read_spherical(cut)
    text = tmp_path / "text.mp4"
    text.write_bytes(b"hello, this is not a video at all")
    with pytest.raises(Mp4Error):
        spherical.read_spherical(text)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.data())
def test_damaged_moov_bytes_give_a_tree_or_mp4error(plain, data):
    with open(plain, "rb") as handle:
        moov = next(b for b in mp4.top_boxes(handle) if b.type == "moov")
        handle.seek(moov.offset)
        raw = bytearray(handle.read(moov.size))
    for _ in range(data.draw(st.integers(1, 8))):
        at = data.draw(st.integers(8, len(raw) - 1))
        raw[at] = data.draw(st.integers(0, 255))
    try:
        boxes, _ = mp4.parse_boxes(bytes(raw[8:]), 1)
    except Mp4Error:
        return
    tree = Box("moov", children=boxes)
    trak = mp4.video_track(tree)
    if trak is not None:
        for entry in mp4.sample_entries(trak):
            if entry.children is not None:
                with contextlib.suppress(Mp4Error):
                    spherical._read_v2(entry)
