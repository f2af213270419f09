"""Turning an upload into a panorama the pipeline accepts, or a clear ``ApiError``.

Order of checks: byte size (413), format from the header (415), pixel size from the header
before decoding (413), 2:1 aspect with one pixel of slack (422), decoding (422). What is
changed is reported in ``notes``: alpha dropped, a one-pixel aspect fix by resizing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from service.api.errors import ApiError
from service.api.settings import Settings
from service.io import codecs, pixels
from service.io.header import CorruptHeaderError, UnsupportedFormatError, read_header


@dataclass
class DecodedImage:
    """A decoded H x 2H panorama (grey or RGB, uint8 or uint16) and what was done to it."""

    image: np.ndarray
    format: str
    width: int
    height: int
    notes: list[str] = field(default_factory=list)


def check_size(data: bytes, settings: Settings) -> None:
    """413 when the upload is larger than ``max_upload_bytes``, 422 when it is empty."""
    if not data:
        raise ApiError(422, "empty_upload", "the uploaded image is empty")
    if len(data) > settings.max_upload_bytes:
        raise ApiError(
            413,
            "upload_too_large",
            f"upload is {len(data)} bytes; the limit is {settings.max_upload_bytes}",
        )


def decode_upload(data: bytes, settings: Settings) -> DecodedImage:
    """Validate and decode an uploaded equirectangular panorama."""
    check_size(data, settings)
    try:
        header = read_header(data)
    except UnsupportedFormatError as exc:
        raise ApiError(415, "unsupported_format", str(exc)) from exc
    except CorruptHeaderError as exc:
        raise ApiError(422, "corrupt_image", f"the image header is unreadable: {exc}") from exc
    width, height = header.width, header.height
    if width > settings.max_width or height > settings.max_height:
        raise ApiError(
            413,
            "image_too_large",
            f"image is {width}x{height}; the limit is {settings.max_width}x{settings.max_height}",
        )
    if height < 2 or abs(width - 2 * height) > 1:
        raise ApiError(
            422,
            "not_equirectangular",
            f"an equirectangular panorama is 2:1 (one pixel of slack); got {width}x{height}",
        )
    try:
        image = codecs.decode_image(data)
    except ValueError as exc:
        raise ApiError(422, "corrupt_image", "the image data could not be decoded") from exc
    if image.shape[1] != width or image.shape[0] != height:
        raise ApiError(422, "corrupt_image", "decoded size differs from the header")
    notes = []
    if image.ndim == 3 and image.shape[2] in (2, 4):
        image = image[:, :, :-1] if image.shape[2] == 4 else image[:, :, :1]
        notes.append("alpha channel dropped")
    if image.dtype not in (np.uint8, np.uint16):
        raise ApiError(415, "unsupported_format", f"pixel type {image.dtype} is not supported")
    if width != 2 * height:
        image = pixels.resize_image(image, (height, 2 * height))
        notes.append(f"resized from {width}x{height} to {2 * height}x{height} to be exactly 2:1")
    return DecodedImage(image, header.format, width, height, notes)
