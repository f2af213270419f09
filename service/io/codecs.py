"""Reading and writing panoramas and depth maps in the project's file formats.

Depth (docs/conventions.md): OpenEXR, float32, one channel named ``Y``, metres along the ray, ZIP
compression, 0 = invalid, never NaN/inf in a file we write; 16-bit PNG depth is millimetres
(0 = invalid). Colour images are read with their bit depth and channel count kept; channel
order is RGB(A) everywhere in this project (OpenCV's BGR stays inside this module).
"""

from __future__ import annotations

import ctypes
import io
import tempfile
from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np
import OpenEXR

from service.io import pixels

DEPTH_CHANNEL = "Y"


def _bgr_to_rgb(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
    return image


def _rgb_to_bgr(image: np.ndarray) -> np.ndarray:
    # the swaps are their own inverses
    return _bgr_to_rgb(image)


def decode_image(data: bytes) -> np.ndarray:
    """Decode encoded image bytes (JPEG, PNG, WebP, TIFF, ...) to RGB(A) or grey, bit depth kept.

    Raises ``ValueError`` when OpenCV cannot decode the bytes.
    """
    buffer = np.frombuffer(data, dtype=np.uint8)
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED) if buffer.size else None
    if image is None:
        raise ValueError("the data is not an image that OpenCV can decode")
    return _bgr_to_rgb(image)


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file as RGB(A) or grey with its bit depth; ``ValueError`` if unreadable."""
    return decode_image(Path(path).read_bytes())


EIGHT_BIT_FORMATS = (".jpg", ".jpeg", ".webp")


def encode_image(image: np.ndarray, ext: str = ".png", quality: int = 95) -> bytes:
    """Encode an RGB(A) or grey image (``ext`` ".png", ".jpg", ".webp", ".tif"), bit depth
    kept where the format holds it: JPEG and WebP are written 8-bit (``pixels.to_8bit``),
    PNG 8 or 16-bit (float images as 16-bit), TIFF as given."""
    if ext in EIGHT_BIT_FORMATS:
        image = pixels.to_8bit(image)
    elif ext == ".png" and image.dtype == np.float32:
        image = pixels.to_16bit(image)
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if ext in (".jpg", ".jpeg") else []
    ok, encoded = cv2.imencode(ext, _rgb_to_bgr(image), params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {image.dtype} {image.shape} image as {ext}")
    return encoded.tobytes()


def write_image(path: str | Path, image: np.ndarray, quality: int = 95) -> None:
    """Write an RGB(A) or grey image; the format follows the file extension."""
    path = Path(path)
    path.write_bytes(encode_image(image, path.suffix.lower(), quality))


def _clean_depth(depth: np.ndarray) -> np.ndarray:
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W). Got shape {depth.shape}.")
    clean = np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(0.0))
    return np.ascontiguousarray(clean, dtype=np.float32)


FLOAT32_MANTISSA_BITS = 23


def round_mantissa(values: np.ndarray, bits: int) -> np.ndarray:
    """float32 ``values`` rounded to ``bits`` mantissa bits (relative error <= 2^-(bits+1)).

    Rounds half away from zero on the bit pattern; ``bits`` = 23 returns the values unchanged.
    The dropped low bits are noise for a depth estimate, and ZIP compresses the rest far better.
    """
    if not 1 <= bits <= FLOAT32_MANTISSA_BITS:
        raise ValueError(f"bits must be in [1, 23]. Got {bits}.")
    drop = FLOAT32_MANTISSA_BITS - bits
    if drop == 0:
        return values
    pattern = np.ascontiguousarray(values, np.float32).view(np.uint32)
    rounded = (pattern + np.uint32(1 << (drop - 1))) & np.uint32((0xFFFFFFFF << drop) & 0xFFFFFFFF)
    return rounded.view(np.float32)


EXR_DEFAULT_ZIP_LEVEL = 4  # OpenEXR's own default zlib level


def set_exr_zip_level(level: int) -> None:
    """Process-wide zlib level, 1 (fastest) .. 9 (smallest), of the ZIP EXR files written after
    the call (OpenEXR's default is ``EXR_DEFAULT_ZIP_LEVEL``).

    Through OpenEXR's C API (``exr_set_default_zip_compression_level``, exported by the Python
    binding's extension module, which does not wrap it); the files stay standard ZIP EXR.
    """
    if not 1 <= level <= 9:
        raise ValueError(f"zip level must be in [1, 9]. Got {level}.")
    try:
        setter = ctypes.CDLL(OpenEXR.__file__).exr_set_default_zip_compression_level
    except (OSError, AttributeError) as exc:
        raise RuntimeError(f"this OpenEXR build cannot set the zip level: {exc}") from exc
    setter.argtypes = [ctypes.c_int]
    setter.restype = None
    setter(level)


def set_exr_threads(threads: int) -> None:
    """Process-wide threads that compress the EXR files written after the call (OpenEXR's
    global pool, shared by every writer; 0: the calling thread compresses)."""
    if threads < 0:
        raise ValueError(f"EXR threads must be >= 0. Got {threads}.")
    OpenEXR.set_global_thread_count(threads)


def depth_exr_file(
    depth: np.ndarray,
    mantissa_bits: int = FLOAT32_MANTISSA_BITS,
    attributes: Mapping[str, object] | None = None,
) -> OpenEXR.File:
    """The OpenEXR file of a depth map in metres (float32, channel ``Y``, ZIP); NaN/inf/<=0
    -> 0. ``mantissa_bits`` < 23 stores the values rounded to that precision
    (``round_mantissa``). ``attributes``: more header attributes (strings, floats, float32
    vectors and 3x3 matrices), e.g. the depth's unit and the rotation applied."""
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(attributes or {})
    channel = round_mantissa(_clean_depth(depth), mantissa_bits)
    return OpenEXR.File(header, {DEPTH_CHANNEL: channel})


def encode_depth_exr(
    depth: np.ndarray,
    mantissa_bits: int = FLOAT32_MANTISSA_BITS,
    attributes: Mapping[str, object] | None = None,
) -> bytes:
    """EXR bytes of a depth map (``depth_exr_file``).

    Written through a temporary file, not a Python stream: OpenEXR calls a stream's
    ``write`` once per block, taking the GIL each time, which beside a busy Python thread
    makes a write several times slower (``python -m bench.bench_exr``).
    """
    with tempfile.NamedTemporaryFile(prefix="upright360-", suffix=".exr") as file:
        depth_exr_file(depth, mantissa_bits, attributes).write(file.name)
        return Path(file.name).read_bytes()


def decode_depth_exr(data: bytes) -> np.ndarray:
    """Depth (H, W) float32 metres from EXR bytes with a ``Y`` channel."""
    try:
        exr = OpenEXR.File(io.BytesIO(data), separate_channels=True)
    except Exception as exc:  # OpenEXR raises its own error types
        raise ValueError(f"not a readable OpenEXR file: {exc}") from exc
    channels = exr.channels()
    if DEPTH_CHANNEL not in channels:
        raise ValueError(f"EXR has no '{DEPTH_CHANNEL}' channel. Got {sorted(channels)}.")
    return np.asarray(channels[DEPTH_CHANNEL].pixels, dtype=np.float32)


def write_depth_exr(
    path: str | Path, depth: np.ndarray, attributes: Mapping[str, object] | None = None
) -> None:
    """Write a depth map in metres as EXR (``depth_exr_file``), straight to ``path``."""
    depth_exr_file(depth, attributes=attributes).write(str(path))


def read_depth_exr(path: str | Path) -> np.ndarray:
    """Read a depth EXR written by ``write_depth_exr`` (or any EXR with a ``Y`` channel)."""
    return decode_depth_exr(Path(path).read_bytes())


def depth_to_png16(depth: np.ndarray) -> np.ndarray:
    """Depth in metres to uint16 millimetres (0 = invalid; beyond 65.535 m saturates)."""
    millimetres = np.rint(_clean_depth(depth) * 1000.0)
    return np.clip(millimetres, 0, 65535).astype(np.uint16)


def encode_depth_png16(depth: np.ndarray) -> bytes:
    """16-bit PNG bytes of a depth map, millimetres."""
    return encode_image(depth_to_png16(depth), ".png")


def decode_depth_png16(data: bytes) -> np.ndarray:
    """Depth in metres (float32) from 16-bit PNG millimetres."""
    image = decode_image(data)
    if image.dtype != np.uint16 or image.ndim != 2:
        raise ValueError(f"a depth PNG is one 16-bit channel. Got {image.dtype} {image.shape}.")
    return image.astype(np.float32) / np.float32(1000.0)


def encode_depth_npy(depth: np.ndarray) -> bytes:
    """``.npy`` bytes of a float32 depth map in metres."""
    stream = io.BytesIO()
    np.save(stream, _clean_depth(depth), allow_pickle=False)
    return stream.getvalue()


def depth_preview(depth: np.ndarray, max_depth: float | None = None) -> np.ndarray:
    """A colour RGB uint8 picture of a depth map (near = warm, far = cool, invalid = black).

    Colour follows inverse depth, scaled to the 2nd..98th percentile unless ``max_depth`` is set.
    """
    depth = _clean_depth(depth)
    valid = depth > 0
    if not valid.any():
        return np.zeros((*depth.shape, 3), np.uint8)
    inverse = np.zeros_like(depth)
    inverse[valid] = 1.0 / depth[valid]
    low = 1.0 / max_depth if max_depth else float(np.percentile(inverse[valid], 2))
    high = float(np.percentile(inverse[valid], 98))
    scaled = np.clip((inverse - low) / max(high - low, 1e-6), 0.0, 1.0)
    coloured = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    coloured[~valid] = 0
    return cv2.cvtColor(coloured, cv2.COLOR_BGR2RGB)
