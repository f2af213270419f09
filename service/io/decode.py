"""Turning uploaded bytes into a panorama the pipeline accepts, or a clear ``InputError``.

Order of checks: empty, format from the header, pixel size from the header before decoding
(``image_too_large``), 2:1 aspect with one pixel of slack (``not_equirectangular``), decoding
(``corrupt_image``). The byte size of an upload is the API's concern (it refuses while
reading). What is changed is reported in ``notes``: alpha dropped, a one-pixel aspect fix by
resizing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from service.errors import InputError
from service.io import codecs, pixels
from service.io.header import read_header


@dataclass(frozen=True)
class DecodeLimits:
    """The largest image accepted, in pixels (read from the header)."""

    max_width: int = 12000
    max_height: int = 6000


@dataclass
class DecodedImage:
    """A decoded H x 2H panorama (grey or RGB, uint8 or uint16) and what was done to it;
    ``width`` x ``height`` is the upload's own size."""

    image: np.ndarray
    format: str
    width: int
    height: int
    notes: list[str] = field(default_factory=list)


def decode_panorama(data: bytes, limits: DecodeLimits) -> DecodedImage:
    """Validate and decode an uploaded equirectangular panorama."""
    if not data:
        raise InputError("empty_upload", "the uploaded image is empty")
    header = read_header(data)
    width, height = header.width, header.height
    if width > limits.max_width or height > limits.max_height:
        raise InputError(
            "image_too_large",
            f"image is {width}x{height}; the limit is {limits.max_width}x{limits.max_height}",
        )
    if height < 2 or abs(width - 2 * height) > 1:
        raise InputError(
            "not_equirectangular",
            f"an equirectangular panorama is 2:1 (one pixel of slack); got {width}x{height}",
        )
    try:
        image = codecs.decode_image(data)
    except ValueError as exc:
        raise InputError("corrupt_image", "the image data could not be decoded") from exc
    if image.shape[1] != width or image.shape[0] != height:
        raise InputError("corrupt_image", "decoded size differs from the header")
    notes = []
    if image.ndim == 3 and image.shape[2] in (2, 4):
        image = image[:, :, :-1] if image.shape[2] == 4 else image[:, :, :1]
        notes.append("alpha channel dropped")
    if image.dtype not in (np.uint8, np.uint16):
        raise InputError("unsupported_format", f"pixel type {image.dtype} is not supported")
    if width != 2 * height:
        image = pixels.resize_image(image, (height, 2 * height))
        notes.append(f"resized from {width}x{height} to {2 * height}x{height} to be exactly 2:1")
    return DecodedImage(image, header.format, width, height, notes)
