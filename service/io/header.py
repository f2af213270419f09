"""Image format and pixel size of an upload, read from its header before any decoding.

Pillow's lazy ``Image.open`` parses only the header (and is fuzzed upstream), so a 100-megapixel
upload is refused before it is allocated. Accepted formats: JPEG (and MPO, multi-picture
JPEG), PNG, WebP and TIFF.
"""

from __future__ import annotations

import io
import struct
import warnings
from dataclasses import dataclass

from PIL import Image, TiffImagePlugin, UnidentifiedImageError

from service.errors import InputError

FORMATS = {"JPEG": "jpeg", "MPO": "jpeg", "PNG": "png", "WEBP": "webp", "TIFF": "tiff"}
EXPECTED = "expected JPEG, PNG, WebP or TIFF"
EXIF_ORIENTATION = 0x0112


@dataclass(frozen=True)
class ImageHeader:
    """Format name ("jpeg", "png", "webp", "tiff"), size in pixels as stored, the EXIF
    orientation (1..8; 1 = as stored) and the number of frames or pages."""

    format: str
    width: int
    height: int
    orientation: int = 1
    frames: int = 1

    @property
    def shown_size(self) -> tuple[int, int]:
        """(width, height) as a viewer shows it: orientations 5-8 swap the sides."""
        return (self.height, self.width) if self.orientation >= 5 else (self.width, self.height)


def read_header(data: bytes) -> ImageHeader:
    """The format and size of encoded image bytes; ``InputError`` ``unsupported_format`` or
    ``corrupt_image``."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data), formats=None) as image:
                name, (width, height) = image.format, image.size
                orientation = int(image.getexif().get(EXIF_ORIENTATION, 1))
                frames = int(getattr(image, "n_frames", 1))
    except UnidentifiedImageError as exc:
        if _signature(data) == "TIFF":  # a sample layout Pillow cannot open (float RGB, say)
            return _tiff_tags(data)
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
    return ImageHeader(
        FORMATS[name], width, height, orientation if 1 <= orientation <= 8 else 1, frames
    )


def _tiff_tags(data: bytes) -> ImageHeader:
    """The size, orientation and page count from a TIFF's tags (Pillow's tag parser)."""
    try:
        stream = io.BytesIO(data)
        tags = TiffImagePlugin.ImageFileDirectory_v2(stream.read(8))
        stream.seek(tags.next)
        tags.load(stream)
        width, height = int(tags[256]), int(tags[257])
    except (KeyError, OSError, SyntaxError, ValueError, EOFError, struct.error) as exc:
        raise InputError("corrupt_image", f"the TIFF header is unreadable: {exc}") from exc
    orientation = int(tags.get(EXIF_ORIENTATION, 1))
    pages = 2 if tags.next else 1  # a second page exists; the first is used
    return ImageHeader("tiff", width, height, orientation if 1 <= orientation <= 8 else 1, pages)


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
