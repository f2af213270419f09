"""The command line, run as a user would: files in, files out."""

from __future__ import annotations

import numpy as np

from service.cli.main import main
from service.geometry import sphere
from service.io import codecs


def test_rotate_tilt_then_align_restores_the_image(tmp_path):
    d = sphere.equirect_directions(64, 128)
    image = (
        np.clip(0.5 + 0.4 * d[..., :1] * [1, 0.5, -1] + 0.1 * d[..., 2:], 0, 1) * 65535
    ).astype(np.uint16)
    src, tilted, back = tmp_path / "a.png", tmp_path / "t.png", tmp_path / "b.png"
    codecs.write_image(src, image)
    v = sphere.pitch_roll_to_vector(30, 40)
    assert main(["rotate", str(src), str(tilted), "--pitch-roll", "30", "40"]) == 0
    assert main(["rotate", str(tilted), str(back), "--align", *map(str, v)]) == 0
    out = codecs.read_image(back)
    assert out.dtype == np.uint16 and out.shape == image.shape
    diff = np.abs(out.astype(float) - image) / 65535
    assert np.median(diff) < 2e-3
    assert not np.array_equal(codecs.read_image(tilted), image)


def test_rotate_reports_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.png"
    codecs.write_image(bad, np.zeros((10, 30, 3), np.uint8))
    assert main(["rotate", str(bad), str(tmp_path / "o.png"), "--align", "0", "0", "1"]) == 2
    assert "W = 2H" in capsys.readouterr().err
    assert main(["rotate", str(bad), str(tmp_path / "o.png"), "--align", "0", "0", "0"]) == 2
