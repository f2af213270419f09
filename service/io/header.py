"""Image format and pixel size of an upload, read from its header before any decoding.

Pillow's lazy ``Image.open`` parses only the header (and is fuzzed upstream), so a 100-megapixel
upload is refused before it is allocated. Accepted formats: JPEG (and MPO, multi-picture
JPEG), PNG, WebP and TIFF.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass

from PIL import Image, UnidentifiedImageError

from service.errors import InputError

FORMATS = {"JPEG": "jpeg", "MPO": "jpeg", "PNG": "png", "WEBP": "webp", "TIFF": "tiff"}
EXPECTED = "expected JPEG, PNG, WebP or TIFF"


@dataclass(frozen=True)
class ImageHeader:
    """Format name ("jpeg", "png", "webp", "tiff") and size in pixels."""

    format: str
    width: int
    height: int


def read_header(data: bytes) -> ImageHeader:
    """The format and size of encoded image bytes; ``InputError`` ``unsupported_format`` or
    ``corrupt_image``."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data), formats=None) as image:
                name, (width, height) = image.format, image.size
    except UnidentifiedImageError as exc:
        if _signature(data) is None:
            raise InputError("unsupported_format", f"unsupported image format: {EXPECTED}") from exc
        raise InputError("corrupt_image", f"the {_signature(data)} header is unreadable") from exc
    except Image.DecompressionBombError as exc:
        raise InputError(
            "image_too_large", f"the image header declares over {Image.MAX_IMAGE_PIXELS} pixels"
        ) from exc
    except (OSError, SyntaxError, ValueError, EOFError) as exc:
        raise InputError("corrupt_image", f"the image header is unreadable: {exc}") from exc
    if name not in FORMATS:
        raise InputError(
            "unsupported_format",
            f"unsupported image format {name}: expected JPEG, PNG, WebP or TIFF",
        )
    return ImageHeader(FORMATS[name], width, height)


def _signature(data: bytes) -> str | None:
    """The accepted format whose magic bytes ``data`` starts with, if any."""
    if data[:3] == b"\xff\xd8\xff":
        return "JPEG"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "PNG"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "WebP"
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        return "TIFF"
    return None
