"""Upload checks before decoding: header sizes of every format, limits, notes."""

from __future__ import annotations

import numpy as np
import pytest

from service.api.errors import INPUT_STATUS
from service.errors import InputError
from service.io import codecs
from service.io.decode import DecodeLimits, decode_panorama
from service.io.header import read_header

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
