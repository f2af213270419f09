"""Image format and pixel size read from the first bytes of an upload, before any decoding.

This lets the service refuse a 100-megapixel upload (413) without allocating it. Supported:
JPEG (SOFn marker), PNG (IHDR), WebP (VP8, VP8L, VP8X) and TIFF (tags 256/257 of the first
IFD, both byte orders).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass


class UnsupportedFormatError(ValueError):
    """The bytes are not JPEG, PNG, WebP or TIFF."""


class CorruptHeaderError(ValueError):
    """The format is recognised but its header is truncated or inconsistent."""


@dataclass(frozen=True)
class ImageHeader:
    """Format name ("jpeg", "png", "webp", "tiff") and size in pixels."""

    format: str
    width: int
    height: int


def read_header(data: bytes) -> ImageHeader:
    """Parse an encoded image's header; ``UnsupportedFormatError`` or ``CorruptHeaderError``."""
    if data[:3] == b"\xff\xd8\xff":
        return _jpeg(data)
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return _png(data)
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return _webp(data)
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        return _tiff(data)
    raise UnsupportedFormatError("unsupported image format: expected JPEG, PNG, WebP or TIFF")


def _need(data: bytes, end: int, fmt: str) -> None:
    if len(data) < end:
        raise CorruptHeaderError(f"truncated {fmt} header")


def _png(data: bytes) -> ImageHeader:
    _need(data, 24, "PNG")
    if data[12:16] != b"IHDR":
        raise CorruptHeaderError("PNG without IHDR chunk")
    width, height = struct.unpack(">II", data[16:24])
    return ImageHeader("png", width, height)


_SOF_MARKERS = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg(data: bytes) -> ImageHeader:
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            raise CorruptHeaderError("JPEG marker expected")
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            pos += 2
            continue
        (length,) = struct.unpack(">H", data[pos + 2 : pos + 4])
        if marker in _SOF_MARKERS:
            _need(data, pos + 9, "JPEG")
            height, width = struct.unpack(">HH", data[pos + 5 : pos + 9])
            return ImageHeader("jpeg", width, height)
        if marker == 0xDA or length < 2:
            break
        pos += 2 + length
    raise CorruptHeaderError("JPEG without a frame header (SOF)")


def _webp(data: bytes) -> ImageHeader:
    _need(data, 30, "WebP")
    chunk = data[12:16]
    if chunk == b"VP8 ":
        if data[23:26] != b"\x9d\x01\x2a":
            raise CorruptHeaderError("WebP VP8 frame tag missing")
        width, height = struct.unpack("<HH", data[26:30])
        return ImageHeader("webp", width & 0x3FFF, height & 0x3FFF)
    if chunk == b"VP8L":
        if data[20] != 0x2F:
            raise CorruptHeaderError("WebP VP8L signature missing")
        bits = int.from_bytes(data[21:25], "little")
        return ImageHeader("webp", (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1)
    if chunk == b"VP8X":
        width = int.from_bytes(data[24:27], "little") + 1
        height = int.from_bytes(data[27:30], "little") + 1
        return ImageHeader("webp", width, height)
    raise CorruptHeaderError(f"unknown WebP chunk {chunk!r}")


def _tiff(data: bytes) -> ImageHeader:
    order = "<" if data[:2] == b"II" else ">"
    _need(data, 8, "TIFF")
    (offset,) = struct.unpack(order + "I", data[4:8])
    _need(data, offset + 2, "TIFF")
    (count,) = struct.unpack(order + "H", data[offset : offset + 2])
    size: dict[int, int] = {}
    for k in range(count):
        entry = offset + 2 + 12 * k
        _need(data, entry + 12, "TIFF")
        tag, kind = struct.unpack(order + "HH", data[entry : entry + 4])
        if tag in (256, 257):
            if kind == 3:  # SHORT
                (value,) = struct.unpack(order + "H", data[entry + 8 : entry + 10])
            elif kind == 4:  # LONG
                (value,) = struct.unpack(order + "I", data[entry + 8 : entry + 12])
            else:
                raise CorruptHeaderError(f"TIFF size tag of type {kind}")
            size[tag] = value
    if 256 not in size or 257 not in size:
        raise CorruptHeaderError("TIFF without width/length tags")
    return ImageHeader("tiff", size[256], size[257])
