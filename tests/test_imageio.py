"""File formats: EXR depth (channel Y, float32, ZIP), PNG16 millimetres, colour bit depth."""

from __future__ import annotations

import tempfile

import numpy as np
import OpenEXR
import pytest

from service.api.metrics import Metrics
from service.api.resources import load_resources
from service.api.settings import Settings
from service.io import codecs
from tests.conftest import MODELS


def test_depth_exr_round_trip_and_header(tmp_path):
    depth = np.random.default_rng(0).uniform(0.5, 20, (16, 32)).astype(np.float32)
    depth[0, 0] = np.nan
    depth[1, 1] = np.inf
    depth[2, 2] = -1.0
    path = tmp_path / "d.exr"
    codecs.write_depth_exr(path, depth)
    exr = OpenEXR.File(str(path), separate_channels=True)
    assert list(exr.channels()) == ["Y"]
    assert exr.header()["compression"] == OpenEXR.ZIP_COMPRESSION
    back = codecs.read_depth_exr(path)
    assert back.dtype == np.float32 and back.shape == depth.shape
    assert back[0, 0] == 0 and back[1, 1] == 0 and back[2, 2] == 0
    mask = np.ones_like(depth, bool)
    mask[[0, 1, 2], [0, 1, 2]] = False
    np.testing.assert_array_equal(back[mask], depth[mask])


@pytest.mark.parametrize("bits", [8, 10, 12])
def test_rounded_mantissa_is_within_half_a_step_and_compresses(bits):
    # a smooth room-like field with a network's float noise in the low bits
    rows, cols = np.mgrid[0:256, 0:512]
    smooth = 0.3 + 40.0 * (1.0 + np.sin(rows / 40.0) * np.cos(cols / 60.0))
    noise = np.random.default_rng(1).uniform(-1e-4, 1e-4, smooth.shape)
    depth = (smooth * (1.0 + noise)).astype(np.float32)
    rounded = codecs.round_mantissa(depth, bits)
    relative = np.abs(rounded.astype(np.float64) - depth) / depth
    assert relative.max() <= 2.0 ** -(bits + 1)
    # the value is the nearest one with that many bits: one step further is always worse
    step = 2.0 ** np.floor(np.log2(depth.astype(np.float64))) * 2.0**-bits
    assert np.all(np.abs(rounded - depth) <= step / 2 + 1e-12)
    assert np.all(rounded.view(np.uint32) & np.uint32((1 << (23 - bits)) - 1) == 0)
    exact = codecs.encode_depth_exr(depth)
    small = codecs.encode_depth_exr(depth, bits)
    assert len(small) < 0.7 * len(exact)
    np.testing.assert_array_equal(codecs.decode_depth_exr(small), rounded)


def test_zip_level_trades_size_for_speed_and_stays_exact():
    rows, cols = np.mgrid[0:512, 0:1024]
    depth = (2.0 + np.sin(rows / 30.0) * np.cos(cols / 45.0) + rows / 400.0).astype(np.float32)
    depth = codecs.round_mantissa(depth, 12)
    sizes = {}
    try:
        for level in (1, 9):
            codecs.set_exr_zip_level(level)
            data = codecs.encode_depth_exr(depth)
            np.testing.assert_array_equal(codecs.decode_depth_exr(data), depth)
            sizes[level] = len(data)
    finally:
        codecs.set_exr_zip_level(codecs.EXR_DEFAULT_ZIP_LEVEL)
    assert sizes[9] < 0.95 * sizes[1]
    for level in (0, 10):
        with pytest.raises(ValueError, match="zip level"):
            codecs.set_exr_zip_level(level)


def test_exr_threads_write_the_same_file_and_leave_no_temporary_file(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where encode_depth_exr writes
    rows, cols = np.mgrid[0:256, 0:512]
    depth = (2.0 + np.sin(rows / 20.0) * np.cos(cols / 35.0)).astype(np.float32)
    before = OpenEXR.global_thread_count()
    try:
        files = {}
        for threads in (0, 2):
            codecs.set_exr_threads(threads)
            files[threads] = codecs.encode_depth_exr(depth)
    finally:
        codecs.set_exr_threads(before)
    assert files[0] == files[2]
    np.testing.assert_array_equal(codecs.decode_depth_exr(files[2]), depth)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="EXR threads"):
        codecs.set_exr_threads(-1)


def test_the_exr_threads_setting_reaches_openexr():
    before = OpenEXR.global_thread_count()
    resources = load_resources(Settings(models_dir=MODELS, exr_threads=3), Metrics())
    try:
        assert OpenEXR.global_thread_count() == 3
    finally:
        resources.close()
        codecs.set_exr_threads(before)


def test_full_mantissa_and_bad_bit_counts():
    depth = np.array([[1.0, 1.0000001, 3.3]], np.float32)
    np.testing.assert_array_equal(codecs.round_mantissa(depth, 23), depth)
    for bits in (0, 24):
        with pytest.raises(ValueError, match="bits"):
            codecs.round_mantissa(depth, bits)


def test_depth_exr_rejects_garbage_and_wrong_channels():
    with pytest.raises(ValueError, match="OpenEXR"):
        codecs.decode_depth_exr(b"not an exr")
    import io

    stream = io.BytesIO()
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"Z": np.ones((4, 8), np.float32)}).write(stream)
    with pytest.raises(ValueError, match="'Y'"):
        codecs.decode_depth_exr(stream.getvalue())


def test_png16_is_millimetres():
    depth = np.array([[0.0, 1.2345, 70.0, np.nan]], np.float32)
    png = codecs.depth_to_png16(depth)
    np.testing.assert_array_equal(png, [[0, 1234, 65535, 0]])
    back = codecs.decode_depth_png16(codecs.encode_depth_png16(depth))
    np.testing.assert_allclose(back, [[0, 1.234, 65.535, 0]], atol=1e-6)


@pytest.mark.parametrize("ext", [".png", ".tif"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("channels", [None, 3, 4])
def test_colour_round_trip_keeps_bit_depth_and_rgb_order(tmp_path, ext, dtype, channels):
    shape = (8, 16) if channels is None else (8, 16, channels)
    image = np.random.default_rng(1).integers(0, np.iinfo(dtype).max, shape).astype(dtype)
    path = tmp_path / f"i{ext}"
    codecs.write_image(path, image)
    back = codecs.read_image(path)
    assert back.dtype == dtype
    np.testing.assert_array_equal(back, image)


def test_rgb_order_is_kept():
    red = np.zeros((4, 8, 3), np.uint8)
    red[..., 0] = 255
    back = codecs.decode_image(codecs.encode_image(red, ".png"))
    assert back[0, 0].tolist() == [255, 0, 0]


def test_decode_garbage_raises():
    with pytest.raises(ValueError, match="decode"):
        codecs.decode_image(b"\x00\x01garbage")
    with pytest.raises(ValueError, match="decode"):
        codecs.decode_image(b"")


def test_depth_preview_marks_invalid_black():
    depth = np.linspace(1, 10, 64, dtype=np.float32).reshape(4, 16)
    depth[0, 0] = 0
    preview = codecs.depth_preview(depth)
    assert preview.shape == (4, 16, 3) and preview.dtype == np.uint8
    assert preview[0, 0].tolist() == [0, 0, 0]
    assert not np.array_equal(preview[1, 0], preview[3, 15])
