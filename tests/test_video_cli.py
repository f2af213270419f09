"""``upright360 video IN OUT`` in this process: the levelled MP4 and its tracks beside it, a
known track fed back, and a clear error for an input it cannot level."""

from __future__ import annotations

import json

import numpy as np

from service.cli.main import main
from service.io import spherical, video
from service.pipeline.up_track import read_known_track
from tests import hostile_video
from tests.test_mp4 import packets


def test_the_command_writes_the_video_and_its_tracks(tmp_path, capsys):
    source = hostile_video.good_video(tmp_path / "in.mp4", seconds=1.0)
    target = tmp_path / "out.mp4"
    assert main(["video", str(source), str(target), "--quiet"]) == 0
    said = capsys.readouterr().out
    assert "15 of 15 frames levelled" in said and "note: no spherical metadata" in said
    assert spherical.read_spherical(target).whole_sphere
    assert packets(target, "audio") == packets(source, "audio")
    track = read_known_track((tmp_path / "out.track.csv").read_text())
    document = json.loads((tmp_path / "out.track.json").read_text())
    assert len(track.vectors) == 15 and document["summary"]["frames"] == 15
    # the track fed back as a known one levels the same way, with no estimate
    again = tmp_path / "again.mp4"
    args = ["video", str(source), str(again), "--up-track", str(tmp_path / "out.track.csv")]
    assert main([*args, "--quiet"]) == 0
    assert "0 key frames" in capsys.readouterr().out
    replayed = read_known_track((tmp_path / "again.track.csv").read_text())
    np.testing.assert_allclose(replayed.vectors, track.vectors, atol=1e-6)


def test_an_input_it_cannot_level_is_a_clear_error(tmp_path, capsys):
    wide = tmp_path / "wide.mp4"
    video.encode_frames(wide, hostile_video.room_frames(3, (96, 256)), 10)
    assert main(["video", str(wide), str(tmp_path / "out.mp4"), "--quiet"]) == 2
    assert "not 2:1" in capsys.readouterr().err
    assert main(["video", str(wide), str(tmp_path / "out.avi")]) == 2
    assert "name it .mp4" in capsys.readouterr().err
