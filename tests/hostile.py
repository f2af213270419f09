"""A corpus of hostile and odd uploads, made here (nothing is downloaded), and the answer each
must get. ``CASES`` is the table: name, the request, the documented status and error code
(None for a 200). The server under test runs with ``MAX_UPLOAD_BYTES`` as its upload limit.
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import httpx
import numpy as np
from PIL import Image

from service.geometry import resample, sphere
from service.io import codecs, metadata, xmp
from service.synthetic import generate

MAX_UPLOAD_BYTES = 4_000_000


@dataclass(frozen=True)
class Case:
    """One request: ``files`` (multipart) or a raw ``content`` with ``headers``."""

    name: str
    status: int
    code: str | None
    files: list[tuple[str, tuple[str, bytes, str]]] | None = None
    data: dict[str, str] = field(default_factory=dict)
    content: bytes | None = None
    headers: dict[str, str] = field(default_factory=dict)

    def request(self) -> dict:
        """Keyword arguments of ``httpx.Client.post``."""
        if self.content is not None:
            return {"content": self.content, "headers": self.headers}
        return {"files": self.files, "data": self.data, "headers": self.headers}


def panorama(height: int = 128) -> np.ndarray:
    """A tilted synthetic room, RGB uint8, H x 2H."""
    room = generate(3, height=height, kind="indoor").rgb
    return resample.rotate(room, sphere.align_rotation(sphere.pitch_roll_to_vector(20, 10)).T)


def pil(image: Image.Image, **options) -> bytes:
    out = io.BytesIO()
    image.save(out, **options)
    return out.getvalue()


def chunk(kind: bytes, data: bytes) -> bytes:
    """A PNG chunk with its CRC."""
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_declaring(width: int, height: int) -> bytes:
    """A well-formed PNG whose IDAT holds far less than its declared size (a bomb's shape)."""
    ihdr = chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
    idat = chunk(b"IDAT", zlib.compress(b"\x00" * 64))
    return b"\x89PNG\r\n\x1a\n" + ihdr + idat + chunk(b"IEND", b"")


def jpeg_declaring(width: int, height: int, rgb: np.ndarray) -> bytes:
    """A real JPEG with its frame header (SOF0) rewritten to another size."""
    data = bytearray(codecs.encode_image(rgb, ".jpg"))
    sof = data.index(b"\xff\xc0")
    data[sof + 5 : sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def webp_declaring(width: int, height: int, rgb: np.ndarray) -> bytes:
    """A real lossless WebP (VP8L) with the size in its header rewritten."""
    data = bytearray(codecs.encode_image(rgb, ".webp"))
    assert data[12:16] == b"VP8L" and data[20] == 0x2F
    bits = int.from_bytes(data[21:25], "little")
    bits = (bits & ~((1 << 28) - 1)) | (width - 1) | ((height - 1) << 14)
    data[21:25] = bits.to_bytes(4, "little")
    return bytes(data)


def tiff_declaring(width: int, height: int) -> bytes:
    """A little-endian TIFF whose first IFD declares a size and one tiny strip."""
    entries = [(256, 4, width), (257, 4, height), (258, 3, 8), (259, 3, 1), (262, 3, 1)]
    entries += [(273, 4, 8 + 2 + 12 * 8 + 4), (278, 4, height), (279, 4, 16)]
    ifd = struct.pack("<H", len(entries))
    for tag, kind, value in entries:
        ifd += struct.pack("<HHII", tag, kind, 1, value)
    return b"II*\x00" + struct.pack("<I", 8) + ifd + struct.pack("<I", 0) + b"\x00" * 16


def float_tiff(rgb: np.ndarray, poison: float | None) -> bytes:
    image = rgb.astype(np.float32) / 255.0
    if poison is not None:
        image[10:20, 10:20] = poison
    return codecs.encode_image(image, ".tif")


def exif_jpeg(rgb: np.ndarray, orientation: int) -> bytes:
    exif = Image.Exif()
    exif[0x0112] = orientation
    return pil(Image.fromarray(rgb), format="JPEG", quality=90, exif=exif.tobytes())


def image_case(name: str, data: bytes, status: int, code: str | None, part: str = "pano"):
    return Case(name, status, code, files=[("image", (part, data, "application/octet-stream"))])


def gpano(**properties: str) -> bytes:
    """An XMP packet with GPano properties given as attribute text."""
    attributes = "".join(f' GPano:{key}="{value}"' for key, value in properties.items())
    return (
        f'<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf="{xmp.RDF_NS}">'
        f'<rdf:Description xmlns:GPano="{xmp.GPANO_NS}"{attributes}/></rdf:RDF></x:xmpmeta>'
    ).encode()


def with_xmp(encoded: bytes, image_format: str, packet: bytes) -> bytes:
    return metadata.embed_metadata(encoded, image_format, None, None, packet)


def extended_xmp_jpeg(jpeg: bytes, declared: int) -> bytes:
    """A JPEG whose main XMP names an Extended XMP that declares ``declared`` bytes."""
    guid = "F" * 32
    main = gpano().replace(
        b"<rdf:Description",
        f'<rdf:Description xmlns:xmpNote="{xmp.XMP_NOTE_NS}" '
        f'xmpNote:HasExtendedXMP="{guid}"'.encode(),
    )
    data = with_xmp(jpeg, "jpeg", main)
    return data[:2] + extended_xmp_segment(guid, declared, 0, b"<x/>") + data[2:]


def extended_xmp_segment(guid: str, total: int, offset: int, part: bytes) -> bytes:
    """A JPEG APP1 Extended XMP segment: ``part`` at ``offset`` of a ``total``-byte packet."""
    body = metadata.EXTENDED_XMP_PREFIX + guid.encode() + struct.pack(">II", total, offset) + part
    return b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body


def xmp_cases() -> list[Case]:
    """Hostile and odd Photo Sphere XMP: ignored with a note (the image answered as it is), 422
    ``invalid_cropped_area`` where the GPano fields cannot place the image, 422
    ``corrupt_image`` where the header reader itself refuses a compressed text bomb."""
    rgb = panorama()
    jpeg, png = codecs.encode_image(rgb, ".jpg"), codecs.encode_image(rgb, ".png")
    webp = codecs.encode_image(rgb, ".webp")
    laughs = b'<!DOCTYPE x [<!ENTITY a0 "' + b"a" * 64 + b'">'
    for k in range(1, 9):  # a8 expands to 64 x 10^8 bytes
        laughs += f'<!ENTITY a{k} "{f"&a{k - 1};" * 10}">'.encode()
    laughs += b"]><x>&a8;</x>"
    external = b'<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]><x>&e;</x>'
    inflating = zlib.compress(b"<x>" + b" " * (16 << 20) + b"</x>")
    bomb_itxt = chunk(b"iTXt", metadata.PNG_XMP_KEYWORD + b"\x00\x01\x00\x00\x00" + inflating)
    ihdr_end = 8 + 25
    rows = [
        ("xmp entity expansion", with_xmp(jpeg, "jpeg", laughs), 200, None),
        ("xmp external entity", with_xmp(png, "png", external), 200, None),
        ("xmp malformed", with_xmp(webp, "webp", b"<x:xmpmeta><rdf:RDF>"), 200, None),
        ("xmp huge in png", with_xmp(png, "png", b"<x>" + b" " * (2 << 20) + b"</x>"), 200, None),
        # Pillow's header reader refuses text chunks inflating past its limit
        ("xmp zlib bomb in png", png[:ihdr_end] + bomb_itxt + png[ihdr_end:], 422, "corrupt_image"),
        ("extended xmp declaring 1 GB", extended_xmp_jpeg(jpeg, 1 << 30), 200, None),
        (
            "xmp with a pose out of range",
            with_xmp(jpeg, "jpeg", gpano(PosePitchDegrees="1e999")),
            200,
            None,
        ),
        (
            "cropped area outside its panorama",
            with_xmp(
                jpeg,
                "jpeg",
                gpano(
                    FullPanoWidthPixels="256",
                    FullPanoHeightPixels="128",
                    CroppedAreaImageWidthPixels="256",
                    CroppedAreaImageHeightPixels="128",
                    CroppedAreaTopPixels="64",
                ),
            ),
            422,
            "invalid_cropped_area",
        ),
        (
            "full panorama not 2:1",
            with_xmp(jpeg, "jpeg", gpano(FullPanoWidthPixels="900", FullPanoHeightPixels="128")),
            422,
            "invalid_cropped_area",
        ),
    ]
    return [image_case(*row) for row in rows]


def cases() -> list[Case]:
    """The corpus: at least 40 uploads with their documented answers."""
    rgb = panorama()
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    jpeg, png = codecs.encode_image(rgb, ".jpg"), codecs.encode_image(rgb, ".png")
    webp, tif = codecs.encode_image(rgb, ".webp"), codecs.encode_image(rgb, ".tif")
    frame_b = Image.fromarray(rgb[::-1].copy())
    pal = Image.fromarray(rgb).quantize(colors=64)
    pal.info["transparency"] = 0
    cmyk = Image.fromarray(rgb).convert("CMYK")
    pages = [Image.fromarray(rgb), frame_b]
    zip_tail = b"PK\x03\x04" + b"\x00" * 26 + b"hidden.txt" + b"not an image"
    ok = (200, None)
    table: list[tuple[str, bytes, int, str | None]] = [
        ("zero bytes", b"", 422, "empty_upload"),
        ("text", b"definitely not an image", 415, "unsupported_format"),
        ("gif", pil(Image.fromarray(rgb), format="GIF"), 415, "unsupported_format"),
        ("bmp", pil(Image.fromarray(rgb), format="BMP"), 415, "unsupported_format"),
        ("jpeg truncated in the scan", jpeg[: len(jpeg) // 2], 422, "corrupt_image"),
        ("jpeg truncated in the header", jpeg[:20], 422, "corrupt_image"),
        ("png truncated in the data", png[: len(png) // 2], 422, "corrupt_image"),
        ("png truncated in the header", png[:30], 422, "corrupt_image"),
        ("webp truncated", webp[: len(webp) // 2], 422, "corrupt_image"),
        ("tiff truncated", tif[: len(tif) // 3], 422, "corrupt_image"),
        ("png with a broken stream", png[:60] + b"\x00" * 200 + png[-12:], 422, "corrupt_image"),
        ("jpeg bomb 60000x30000", jpeg_declaring(60000, 30000, rgb), 413, "image_too_large"),
        ("png bomb 100000x50000", png_declaring(100000, 50000), 413, "image_too_large"),
        ("png bomb 20000x10000", png_declaring(20000, 10000), 413, "image_too_large"),
        ("webp bomb 16000x8000", webp_declaring(16000, 8000, rgb), 413, "image_too_large"),
        ("tiff bomb 100000x50000", tiff_declaring(100000, 50000), 413, "image_too_large"),
        ("1x1", codecs.encode_image(rgb[:1, :1], ".png"), 422, "not_equirectangular"),
        ("3:1", codecs.encode_image(rgb[:80, :240], ".png"), 422, "not_equirectangular"),
        ("2:1 but 4x2", codecs.encode_image(rgb[:2, :4], ".png"), 422, "image_too_small"),
        ("2:1 at 32x16", codecs.encode_image(rgb[::8, ::8], ".png"), *ok),
        ("16-bit png", codecs.encode_image(rgb.astype(np.uint16) * 257, ".png"), *ok),
        ("float tiff", float_tiff(rgb, None), *ok),
        ("float tiff with nan", float_tiff(rgb, float("nan")), 422, "corrupt_image"),
        ("float tiff with inf", float_tiff(rgb, float("inf")), 422, "corrupt_image"),
        ("cmyk jpeg", pil(cmyk, format="JPEG"), *ok),
        ("palette png with alpha", pil(pal, format="PNG"), *ok),
        ("grey+alpha png", pil(Image.fromarray(np.dstack([grey, grey]), "LA"), format="PNG"), *ok),
        ("grey jpeg", codecs.encode_image(grey, ".jpg"), *ok),
        (
            "animated webp",
            pil(pages[0], format="WEBP", save_all=True, append_images=pages[1:]),
            *ok,
        ),
        ("animated png", pil(pages[0], format="PNG", save_all=True, append_images=pages[1:]), *ok),
        (
            "multi-page tiff",
            pil(pages[0], format="TIFF", save_all=True, append_images=pages[1:]),
            *ok,
        ),
        ("exif orientation 3", exif_jpeg(rgb, 3), *ok),
        ("exif orientation 6 on a 2:1 picture", exif_jpeg(rgb, 6), 422, "not_equirectangular"),
        (
            "exif orientation 6 on a 1:2 picture",
            exif_jpeg(np.ascontiguousarray(np.rot90(rgb)), 6),
            *ok,
        ),
        ("progressive jpeg", pil(Image.fromarray(rgb), format="JPEG", progressive=True), *ok),
        ("polyglot jpeg + zip", jpeg + zip_tail, *ok),
        ("one pixel too wide", codecs.encode_image(rgb[:, :-1].copy(), ".png"), *ok),
        ("lossy webp", webp, *ok),
        ("16-bit tiff", codecs.encode_image(rgb.astype(np.uint16) * 257, ".tif"), *ok),
    ]
    corpus = [image_case(*row) for row in table]
    corpus += [
        Case("wrong part content type", 200, None, files=[("image", ("p.txt", png, "text/plain"))]),
        Case("wrong extension", 200, None, files=[("image", ("p.jpg", png, "image/jpeg"))]),
        Case(
            "not multipart",
            422,
            "invalid_request",
            content=jpeg,
            headers={"Content-Type": "image/jpeg"},
        ),
        Case(
            "two files",
            422,
            "invalid_request",
            files=[
                ("image", ("a.jpg", jpeg, "image/jpeg")),
                ("image", ("b.jpg", jpeg, "image/jpeg")),
            ],
        ),
        Case(
            "no image field",
            422,
            "invalid_request",
            files=[("photo", ("a.jpg", jpeg, "image/jpeg"))],
        ),
        Case(
            "a huge form field",
            422,
            "invalid_request",
            files=[("image", ("a.jpg", jpeg, "image/jpeg"))],
            data={"note": "x" * 100_000},
        ),
        Case(
            "too many fields",
            422,
            "invalid_request",
            files=[("image", ("a.jpg", jpeg, "image/jpeg"))],
            data={f"f{k}": "1" for k in range(20)},
        ),
        Case(
            "over the upload limit",
            413,
            "upload_too_large",
            files=[
                (
                    "image",
                    (
                        "big.png",
                        b"\x89PNG\r\n\x1a\n" + b"\x00" * (MAX_UPLOAD_BYTES + 10),
                        "image/png",
                    ),
                )
            ],
        ),
        Case(
            "malformed multipart",
            422,
            "invalid_request",
            content=b'--other\r\nContent-Disposition: form-data; name="image"\r\n\r\nxx',
            headers={"Content-Type": "multipart/form-data; boundary=expected"},
        ),
    ]
    return corpus + xmp_cases()


ENDPOINTS = ("/upright", "/depth", "/pipeline")


def rss_mb(pid: int) -> float:
    """Resident memory of a process, MB (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


@dataclass
class CorpusRun:
    """What the corpus got from a server: each case's (status, code), the cases answered
    otherwise than documented, whether /healthz answered after each, and the server's memory
    before and after (MB)."""

    answers: list[tuple[Case, int, str | None]]
    wrong: list[str]
    healthy: bool
    rss_before: float
    rss_after: float


def run_corpus(url: str, pid: int) -> CorpusRun:
    """Send every case (cycling through the three estimating endpoints) after a warm-up."""
    answers, wrong, healthy = [], [], True
    with httpx.Client(base_url=url, timeout=60) as http:
        warm = {"image": ("p.jpg", codecs.encode_image(panorama(), ".jpg"))}
        for endpoint in ENDPOINTS:
            http.post(endpoint, files=warm).raise_for_status()
        before = rss_mb(pid)
        for k, case in enumerate(cases()):
            response = http.post(ENDPOINTS[k % 3], **case.request())
            code = None if response.status_code == 200 else response.json()["error"]["code"]
            answers.append((case, response.status_code, code))
            if (response.status_code, code) != (case.status, case.code):
                wrong.append(f"{case.name}: {response.status_code} {response.text[:120]}")
            healthy &= http.get("/healthz").status_code == 200
        after = rss_mb(pid)
    return CorpusRun(answers, wrong, healthy, before, after)
