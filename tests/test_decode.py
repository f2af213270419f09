"""Upload checks before decoding: header sizes of every format, limits, notes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from service.api.errors import INPUT_STATUS
from service.errors import InputError
from service.io import codecs
from service.io.decode import DecodeLimits, decode_panorama, jpeg_scale
from service.io.header import read_header
from tests.hostile import exif_jpeg

LIMITS = DecodeLimits(max_width=400, max_height=200)


@pytest.mark.parametrize(
    "ext, channels",
    [
        (e, c)
        for e in (".jpg", ".png", ".webp", ".tif")
        for c in (None, 3, 4)
        if (e, c) != (".jpg", 4)
    ],
)
def test_header_size_matches_the_encoded_image(ext, channels):
    shape = (37, 74) if channels is None else (37, 74, channels)
    image = np.random.default_rng(0).integers(0, 255, shape).astype(np.uint8)
    header = read_header(codecs.encode_image(image, ext))
    assert (header.width, header.height) == (74, 37)
    assert header.format == {".jpg": "jpeg", ".png": "png", ".webp": "webp", ".tif": "tiff"}[ext]


def test_header_errors():
    for data, code in (
        (b"GIF89a....", "unsupported_format"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "corrupt_image"),
        (b"\xff\xd8\xff\xe0\x00\x10JFIF\x00", "corrupt_image"),
    ):
        with pytest.raises(InputError) as info:
            read_header(data)
        assert info.value.code == code


def error_of(data: bytes) -> tuple[int, str]:
    with pytest.raises(InputError) as info:
        decode_panorama(data, LIMITS)
    return INPUT_STATUS[info.value.code], info.value.code


def test_limits_and_aspect():
    ok = np.zeros((100, 200, 3), np.uint8)
    assert decode_panorama(codecs.encode_image(ok, ".png"), LIMITS).image.shape == (100, 200, 3)
    assert error_of(codecs.encode_image(np.zeros((250, 500, 3), np.uint8), ".png")) == (
        413,
        "image_too_large",
    )
    assert error_of(codecs.encode_image(np.zeros((100, 150, 3), np.uint8), ".png")) == (
        422,
        "not_equirectangular",
    )
    assert error_of(b"") == (422, "empty_upload")


def test_notes_report_every_change():
    rgba = np.zeros((100, 200, 4), np.uint8)
    decoded = decode_panorama(codecs.encode_image(rgba, ".png"), LIMITS)
    assert decoded.image.shape == (100, 200, 3) and decoded.notes == ["alpha channel dropped"]
    wide = np.zeros((100, 201), np.uint16)
    decoded = decode_panorama(codecs.encode_image(wide, ".png"), LIMITS)
    assert decoded.image.shape == (100, 200) and decoded.image.dtype == np.uint16
    assert decoded.notes == ["resized from 201x100 to 200x100 to be exactly 2:1"]
    assert (decoded.width, decoded.height) == (201, 100)


@pytest.mark.parametrize(
    "width, height, min_rows, scale",
    [
        (2048, 1024, 512, 2),
        (4096, 2048, 512, 4),
        (8192, 4096, 512, 8),
        (2048, 1024, 160, 4),
        (2000, 1000, 512, 1),  # half would be 500 rows
        (2050, 1025, 160, 1),  # odd rows: no exact fraction
        (2049, 1024, 160, 1),  # 2:1 only after the one-pixel fix
        (2048, 1024, None, 1),
    ],
)
def test_jpeg_scale(width, height, min_rows, scale):
    assert jpeg_scale(width, height, min_rows) == scale


def smooth_panorama(height: int, seed: int = 0) -> np.ndarray:
    """A photo-like RGB panorama: smooth colour fields and a few hard edges."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 255, (height // 32, height // 16, 3)).astype(np.uint8)
    image = cv2.resize(small, (2 * height, height), interpolation=cv2.INTER_CUBIC)
    image[height // 3 : height // 3 + 4] = 255
    image[:, height // 2 : height // 2 + 3] = 0
    return image


def test_a_jpeg_decoded_smaller_is_the_area_downscale_and_says_so():
    rgb = smooth_panorama(512)
    data = codecs.encode_image(rgb, ".jpg", 90)
    limits = DecodeLimits()
    full = decode_panorama(data, limits)
    small = decode_panorama(data, limits, min_rows=128)
    assert small.scale == 4 and small.image.shape == (128, 256, 3)
    assert (small.width, small.height) == (1024, 512) and full.scale == 1
    assert small.notes == ["decoded at 1/4 scale (256x128): all the answer needs"]
    area = cv2.resize(full.image, (256, 128), interpolation=cv2.INTER_AREA)
    # libjpeg's scaled inverse DCT against an area average of the full decode: 0.53 grey
    # levels on average here (a nearest-pixel downscale: 6.3)
    assert np.abs(small.image.astype(int) - area.astype(int)).mean() < 1.5
    png = decode_panorama(codecs.encode_image(rgb, ".png"), limits, min_rows=128)
    assert png.scale == 1 and png.image.shape == rgb.shape and png.notes == []


def test_a_jpeg_decoded_smaller_keeps_its_exif_orientation():
    rgb = smooth_panorama(256, seed=1)
    turned = np.ascontiguousarray(np.rot90(rgb, 1))  # stored turned; orientation 6 turns back
    data = exif_jpeg(turned, 6)
    full = decode_panorama(data, DecodeLimits())
    small = decode_panorama(data, DecodeLimits(), min_rows=64)
    assert full.image.shape == (256, 512, 3) and small.image.shape == (64, 128, 3)
    area = cv2.resize(full.image, (128, 64), interpolation=cv2.INTER_AREA)
    assert np.abs(small.image.astype(int) - area.astype(int)).mean() < 1.5
    assert small.notes[0] == "EXIF orientation 6 applied"
