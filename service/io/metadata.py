"""An image file's metadata blocks (EXIF, ICC profile, XMP) read from, and written into, JPEG,
PNG and WebP bytes, without decoding or re-encoding any pixel.

Where they live: JPEG APP1 ``Exif``, APP1 XMP and Extended XMP (chunks of one packet named by
its GUID), APP2 ``ICC_PROFILE`` (in sequence); PNG ``eXIf``, ``iCCP`` (zlib) and ``iTXt``
``XML:com.adobe.xmp``; WebP ``EXIF``, ``ICCP`` and ``XMP `` chunks (with a ``VP8X`` header on
writing). Reading never fails on a metadata problem: what is not read is said in ``notes``.
EXIF travels as TIFF bytes (without the ``Exif\\0\\0`` prefix).
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field

from PIL import Image

from service.io import xmp
from service.io.header import EXIF_ORIENTATION
from service.io.xmp import MAX_XMP_BYTES, PhotoSphere, XmpError

EXIF_PREFIX = b"Exif\x00\x00"
XMP_PREFIX = b"http://ns.adobe.com/xap/1.0/\x00"
EXTENDED_XMP_PREFIX = b"http://ns.adobe.com/xmp/extension/\x00"
ICC_PREFIX = b"ICC_PROFILE\x00"
PNG_XMP_KEYWORD = b"XML:com.adobe.xmp"
MAX_ICC_BYTES = 4 << 20
MAX_EXIF_BYTES = 1 << 20
_JPEG_CHUNK = 65533 - 2  # the largest APPn payload
EXIF_GPS_IFD = 0x8825


@dataclass
class ImageMetadata:
    """An input's metadata: ``exif`` (TIFF bytes), ``icc`` (the profile), ``photo_sphere``
    (its GPano properties) and ``notes`` on what could not be read."""

    exif: bytes | None = None
    icc: bytes | None = None
    photo_sphere: PhotoSphere | None = None
    notes: list[str] = field(default_factory=list)


@dataclass
class _Blocks:
    exif: bytes | None = None
    icc: bytes | None = None
    xmp: bytes | None = None
    extended: dict[str, list[tuple[int, int, bytes]]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def read_metadata(data: bytes, image_format: str) -> ImageMetadata:
    """The metadata of encoded ``data`` of ``image_format`` (``jpeg``, ``png``, ``webp``;
    others have none read)."""
    reader = {"jpeg": _jpeg_blocks, "png": _png_blocks, "webp": _webp_blocks}.get(image_format)
    if reader is None:
        return ImageMetadata()
    try:
        blocks = reader(data)
    except (struct.error, IndexError, ValueError, zlib.error) as exc:
        return ImageMetadata(notes=[f"metadata not read: {exc}"])
    sphere = None
    if blocks.xmp is not None:
        try:
            found = xmp.read_packet(blocks.xmp)
            properties = dict(found.gpano)
            if found.extended_guid and found.extended_guid in blocks.extended:
                extended = _assemble(blocks.extended[found.extended_guid])
                properties.update(xmp.read_packet(extended).gpano)
            sphere = xmp.photo_sphere(properties)
        except XmpError as exc:
            blocks.notes.append(f"XMP ignored: {exc}")
    if blocks.exif is not None and len(blocks.exif) > MAX_EXIF_BYTES:
        blocks.notes.append(f"EXIF of {len(blocks.exif)} bytes ignored (over {MAX_EXIF_BYTES})")
        blocks.exif = None
    return ImageMetadata(blocks.exif, blocks.icc, sphere, blocks.notes)


def _assemble(chunks: list[tuple[int, int, bytes]]) -> bytes:
    """An Extended XMP packet from its (full length, offset, data) chunks."""
    total = chunks[0][0]
    if total > MAX_XMP_BYTES:
        raise XmpError(f"Extended XMP of {total} bytes, over {MAX_XMP_BYTES}")
    packet = bytearray(total)
    for length, offset, data in chunks:
        if length != total or offset + len(data) > total:
            raise XmpError("Extended XMP chunks that do not fit together")
        packet[offset : offset + len(data)] = data
    return bytes(packet)


def _jpeg_blocks(data: bytes) -> _Blocks:
    blocks, icc = _Blocks(), []
    i = 2
    while i + 4 <= len(data) and data[i] == 0xFF:
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        if marker in (0xDA, 0xD9):  # start of scan: no metadata after it
            break
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        payload = data[i + 4 : i + 2 + length]
        i += 2 + length
        if marker == 0xE1 and payload.startswith(EXIF_PREFIX) and blocks.exif is None:
            blocks.exif = payload[len(EXIF_PREFIX) :]
        elif marker == 0xE1 and payload.startswith(XMP_PREFIX) and blocks.xmp is None:
            blocks.xmp = payload[len(XMP_PREFIX) :]
        elif marker == 0xE1 and payload.startswith(EXTENDED_XMP_PREFIX):
            body = payload[len(EXTENDED_XMP_PREFIX) :]
            guid = body[:32].decode("ascii", "replace")
            total, offset = struct.unpack(">II", body[32:40])
            chunks = blocks.extended.setdefault(guid, [])
            if len(chunks) < 64:
                chunks.append((total, offset, body[40:]))
        elif marker == 0xE2 and payload.startswith(ICC_PREFIX) and len(payload) > 14:
            icc.append((payload[12], payload[14:]))
    if icc:
        profile = b"".join(part for _, part in sorted(icc))
        blocks.icc = profile if len(profile) <= MAX_ICC_BYTES else None
    return blocks


def _inflate(data: bytes, limit: int) -> bytes:
    inflater = zlib.decompressobj()
    out = inflater.decompress(data, limit + 1)
    if len(out) > limit:
        raise ValueError(f"a compressed block inflates past {limit} bytes")
    return out


def _png_blocks(data: bytes) -> _Blocks:
    blocks = _Blocks()
    i = 8
    while i + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[i : i + 8])
        body = data[i + 8 : i + 8 + length]
        i += 12 + length
        if kind == b"IEND":
            break
        if kind == b"eXIf" and blocks.exif is None:
            blocks.exif = body[len(EXIF_PREFIX) :] if body.startswith(EXIF_PREFIX) else body
        elif kind == b"iCCP" and blocks.icc is None:
            name_end = body.index(b"\x00")
            try:
                blocks.icc = _inflate(body[name_end + 2 :], MAX_ICC_BYTES)
            except (ValueError, zlib.error) as exc:
                blocks.notes.append(f"ICC profile not read: {exc}")
        elif kind == b"iTXt" and body.startswith(PNG_XMP_KEYWORD + b"\x00") and not blocks.xmp:
            rest = body[len(PNG_XMP_KEYWORD) + 1 :]
            compressed = rest[0] == 1
            rest = rest[2:]
            rest = rest[rest.index(b"\x00") + 1 :]  # language tag
            text = rest[rest.index(b"\x00") + 1 :]  # translated keyword
            try:
                blocks.xmp = _inflate(text, MAX_XMP_BYTES) if compressed else text
            except (ValueError, zlib.error) as exc:
                blocks.notes.append(f"XMP ignored: {exc}")
    return blocks


def _webp_chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    """The (fourcc, body) chunks of a RIFF WebP."""
    chunks, i = [], 12
    while i + 8 <= len(data):
        kind, length = struct.unpack("<4sI", data[i : i + 8])
        chunks.append((kind, data[i + 8 : i + 8 + length]))
        i += 8 + length + (length & 1)
    return chunks


def _webp_blocks(data: bytes) -> _Blocks:
    blocks = _Blocks()
    for kind, body in _webp_chunks(data):
        if kind == b"EXIF" and blocks.exif is None:
            blocks.exif = body[len(EXIF_PREFIX) :] if body.startswith(EXIF_PREFIX) else body
        elif kind == b"ICCP" and blocks.icc is None:
            blocks.icc = body if len(body) <= MAX_ICC_BYTES else None
        elif kind == b"XMP " and blocks.xmp is None:
            blocks.xmp = body
    return blocks


def output_exif(exif: bytes | None, keep_location: bool) -> tuple[bytes | None, str | None]:
    """An input's EXIF for an output whose pixels are shown as stored: the orientation set
    to 1 (it was applied), the GPS block dropped unless ``keep_location``. Returns the TIFF
    bytes (None: nothing to write) and a note when the EXIF could not be kept."""
    if exif is None:
        return None, None
    try:
        tags = Image.Exif()
        tags.load(EXIF_PREFIX + exif)
        if EXIF_ORIENTATION in tags:
            tags[EXIF_ORIENTATION] = 1
        if not keep_location and EXIF_GPS_IFD in tags:
            del tags[EXIF_GPS_IFD]
        written = tags.tobytes()
    except Exception as exc:  # Pillow's EXIF parser raises many kinds on a damaged block
        return None, f"the input's EXIF could not be carried over: {type(exc).__name__}"
    return written[len(EXIF_PREFIX) :], None


def embed_metadata(
    encoded: bytes,
    image_format: str,
    exif: bytes | None = None,
    icc: bytes | None = None,
    xmp_packet: bytes | None = None,
) -> bytes:
    """``encoded`` image bytes (``jpeg``, ``png`` or ``webp``, as OpenCV writes them) with
    the EXIF (TIFF bytes), ICC profile and XMP packet given written in."""
    writer = {"jpeg": _jpeg_with, "png": _png_with, "webp": _webp_with}[image_format]
    return writer(encoded, exif, icc, xmp_packet)


def _segment(marker: int, payload: bytes) -> bytes:
    return struct.pack(">BBH", 0xFF, marker, len(payload) + 2) + payload


def _jpeg_with(data: bytes, exif: bytes | None, icc: bytes | None, packet: bytes | None) -> bytes:
    insert = 2
    if data[2:4] == b"\xff\xe0":  # after the JFIF header
        insert = 4 + struct.unpack(">H", data[4:6])[0]
    segments = []
    if exif:
        segments.append(_segment(0xE1, EXIF_PREFIX + exif))
    if packet:
        segments.append(_segment(0xE1, XMP_PREFIX + packet))
    if icc:
        size = _JPEG_CHUNK - len(ICC_PREFIX) - 2
        parts = [icc[k : k + size] for k in range(0, len(icc), size)]
        for n, part in enumerate(parts, 1):
            segments.append(_segment(0xE2, ICC_PREFIX + bytes([n, len(parts)]) + part))
    return data[:insert] + b"".join(segments) + data[insert:]


def _png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _png_with(data: bytes, exif: bytes | None, icc: bytes | None, packet: bytes | None) -> bytes:
    insert = 8 + 12 + struct.unpack(">I", data[8:12])[0]  # after IHDR
    chunks = []
    if icc:
        chunks.append(_png_chunk(b"iCCP", b"icc\x00\x00" + zlib.compress(icc)))
    if exif:
        chunks.append(_png_chunk(b"eXIf", exif))
    if packet:
        chunks.append(_png_chunk(b"iTXt", PNG_XMP_KEYWORD + b"\x00\x00\x00\x00\x00" + packet))
    return data[:insert] + b"".join(chunks) + data[insert:]


def _riff_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack("<4sI", kind, len(body)) + body + (b"\x00" if len(body) & 1 else b"")


def _webp_size(data: bytes) -> tuple[int, int]:
    with Image.open(io.BytesIO(data)) as image:
        return image.size


def _webp_with(data: bytes, exif: bytes | None, icc: bytes | None, packet: bytes | None) -> bytes:
    width, height = _webp_size(data)
    chunks = [c for c in _webp_chunks(data) if c[0] not in (b"VP8X", b"ICCP", b"EXIF", b"XMP ")]
    alpha = any(kind == b"ALPH" for kind, _ in chunks) or (
        chunks and chunks[0][0] == b"VP8L" and bool(chunks[0][1][4] & 0x10)
    )
    flags = (0x20 if icc else 0) | (0x10 if alpha else 0) | (0x08 if exif else 0)
    flags |= 0x04 if packet else 0
    header = bytes([flags, 0, 0, 0]) + (width - 1).to_bytes(3, "little")
    header += (height - 1).to_bytes(3, "little")
    body = _riff_chunk(b"VP8X", header)
    body += _riff_chunk(b"ICCP", icc) if icc else b""
    body += b"".join(_riff_chunk(kind, part) for kind, part in chunks)
    body += _riff_chunk(b"EXIF", exif) if exif else b""
    body += _riff_chunk(b"XMP ", packet) if packet else b""
    return b"RIFF" + struct.pack("<I", 4 + len(body)) + b"WEBP" + body
