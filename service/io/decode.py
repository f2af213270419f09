"""Turning uploaded bytes into a panorama the pipeline accepts, or a clear ``InputError``.

Order of checks: empty, format from the header, pixel size from the header before decoding
(``image_too_large``, ``image_too_small``), 2:1 aspect with one pixel of slack as a viewer
shows the image (``not_equirectangular``), decoding (``corrupt_image``: undecodable,
truncated, non-finite pixels). The byte size of an upload is the API's concern (it refuses
while reading). Every accepted kind becomes grey or RGB, uint8 or uint16; what is changed is
reported in ``notes``: alpha dropped, an EXIF orientation applied, the first of several frames
used, float pixels converted to 16 bit (and clipped to 0..1), a one-pixel aspect fix by
resizing. A partial photo sphere (GPano cropped-area fields, ``io.partial``) is placed in its
full canvas, ``valid`` marking the captured part; the checks then apply to the canvas.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from service.errors import InputError
from service.io import codecs, partial, pixels
from service.io.header import read_header
from service.io.metadata import ImageMetadata, read_metadata

JPEG_END = b"\xff\xd9"
# EXIF orientation -> (transpose first, then flip code of cv2.flip or None): how to show it
_ORIENTATIONS = {
    2: (False, 1),
    3: (False, -1),
    4: (False, 0),
    5: (True, None),
    6: (True, 1),
    7: (True, -1),
    8: (True, 0),
}


@dataclass(frozen=True)
class DecodeLimits:
    """The largest and the smallest image accepted, in pixels (read from the header)."""

    max_width: int = 12000
    max_height: int = 6000
    min_height: int = 16


@dataclass
class DecodedImage:
    """A decoded H x 2H panorama (grey or RGB, uint8 or uint16) and what was done to it;
    ``width`` x ``height`` is the upload's own size, as a viewer shows it. ``metadata``: the
    file's EXIF, ICC profile and Photo Sphere properties; ``valid``: for a partial panorama,
    which pixels of the full canvas ``image`` were captured (None: all)."""

    image: np.ndarray
    format: str
    width: int
    height: int
    notes: list[str] = field(default_factory=list)
    metadata: ImageMetadata = field(default_factory=ImageMetadata)
    valid: np.ndarray | None = None


def oriented(image: np.ndarray, orientation: int) -> np.ndarray:
    """The stored pixels turned as EXIF ``orientation`` (1..8) says a viewer shows them."""
    if orientation not in _ORIENTATIONS:
        return image
    transpose, flip = _ORIENTATIONS[orientation]
    if transpose:
        image = np.swapaxes(image, 0, 1)
    if flip is not None:
        image = cv2.flip(np.ascontiguousarray(image), flip)
    return np.ascontiguousarray(image)


def decode_panorama(data: bytes, limits: DecodeLimits) -> DecodedImage:
    """Validate and decode an uploaded equirectangular panorama."""
    if not data:
        raise InputError("empty_upload", "the uploaded image is empty")
    header = read_header(data)
    metadata = read_metadata(data, header.format)
    area = partial.cropped_area(metadata.photo_sphere, header.shown_size)
    width, height = (area.full_width, area.full_height) if area else header.shown_size
    if width > limits.max_width or height > limits.max_height:
        raise InputError(
            "image_too_large",
            f"image is {width}x{height}; the limit is {limits.max_width}x{limits.max_height}",
        )
    if height < 2 or abs(width - 2 * height) > 1:
        turned = " (after its EXIF orientation)" if header.orientation >= 5 else ""
        raise InputError(
            "not_equirectangular",
            f"an equirectangular panorama is 2:1 (one pixel of slack); got {width}x{height}"
            + turned,
        )
    if height < limits.min_height:
        raise InputError(
            "image_too_small",
            f"image is {width}x{height}; a panorama needs at least {limits.min_height} rows",
        )
    if header.format == "jpeg" and JPEG_END not in data[2:]:
        raise InputError("corrupt_image", "the JPEG data is truncated (no end marker)")
    try:
        image = codecs.decode_image(data)
    except ValueError as exc:
        raise InputError("corrupt_image", "the image data could not be decoded") from exc
    notes = list(metadata.notes)
    if header.orientation != 1:
        image = oriented(image, header.orientation)
        notes.append(f"EXIF orientation {header.orientation} applied")
    if image.shape[1::-1] != header.shown_size:
        raise InputError("corrupt_image", "decoded size differs from the header")
    if header.frames > 1:
        notes.append(f"the first of {header.frames} frames used")
    if image.ndim == 3 and image.shape[2] in (2, 4):
        image = image[:, :, :-1] if image.shape[2] == 4 else image[:, :, 0]
        notes.append("alpha channel dropped")
    if image.dtype in (np.float32, np.float64):
        image = _float_to_16bit(image, notes)
    if image.dtype not in (np.uint8, np.uint16):
        raise InputError("unsupported_format", f"pixel type {image.dtype} is not supported")
    valid = None
    if area is not None:
        image, valid = partial.place(image, area)
        notes.append(
            f"partial panorama placed at left {area.left}, top {area.top} of its "
            f"{area.full_width}x{area.full_height} canvas; the rest is invalid"
        )
    elif width != 2 * height:
        image = pixels.resize_image(image, (height, 2 * height))
        notes.append(f"resized from {width}x{height} to {2 * height}x{height} to be exactly 2:1")
    shown_width, shown_height = header.shown_size
    return DecodedImage(image, header.format, shown_width, shown_height, notes, metadata, valid)


def _float_to_16bit(image: np.ndarray, notes: list[str]) -> np.ndarray:
    """A float image (0..1) as uint16; ``corrupt_image`` for NaN or infinite values."""
    image = image.astype(np.float32, copy=False)
    if not np.all(np.isfinite(image)):
        raise InputError("corrupt_image", "the image has NaN or infinite pixel values")
    outside = float(np.mean((image < 0.0) | (image > 1.0)))
    notes.append(
        "float pixels converted to 16 bit"
        + (f" ({100 * outside:.1f}% outside 0..1 clipped)" if outside else "")
    )
    return pixels.to_16bit(image)
