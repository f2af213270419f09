"""Reading uploads: a ``multipart/form-data`` body with one file field, ``image`` (an image)
or ``video`` (a video, and an optional ``track``: a known up track as CSV).

The body is parsed as it streams in (python-multipart). An image is held in memory: nothing
a caller sends as an image is ever written to disk. A video streams into a file the caller of
``read_video_upload`` gives (the job's folder, ``api.jobs``), never whole in memory. A body is
refused (413 ``upload_too_large``) as soon as its file passes the byte limit, or before
reading when its ``Content-Length`` says so: the one place where upload sizes are checked.
Besides its files a body may carry at most ``MAX_FIELDS`` small fields of at most
``MAX_FIELD_BYTES`` each (ignored); anything else is 422 ``invalid_request``.
"""

from __future__ import annotations

from typing import BinaryIO

from fastapi import Request
from python_multipart.multipart import MultipartParseError, MultipartParser, parse_options_header

from service.errors import InputError

IMAGE_FIELD = "image"
VIDEO_FIELD = "video"
TRACK_FIELD = "track"
MAX_TRACK_BYTES = 32 << 20  # a known track's CSV: a frame a line, an hour at 60 fps
MAX_FIELDS = 8
MAX_FIELD_BYTES = 1024
ENVELOPE_BYTES = 64 * 1024  # boundaries, part headers and small fields beside the image
REQUEST_BODY = {
    "required": True,
    "content": {
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "required": [IMAGE_FIELD],
                "properties": {
                    IMAGE_FIELD: {
                        "type": "string",
                        "format": "binary",
                        "description": "equirectangular panorama, 2:1",
                    }
                },
            }
        }
    },
}
"""The OpenAPI request body of every route that takes an image."""
VIDEO_REQUEST_BODY = {
    "required": True,
    "content": {
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "required": [VIDEO_FIELD],
                "properties": {
                    VIDEO_FIELD: {
                        "type": "string",
                        "format": "binary",
                        "description": "equirectangular 360 video (MP4, MOV, MKV, WebM, MPEG-TS, "
                        "AVI), frames 2:1 or described by spherical metadata",
                    },
                    TRACK_FIELD: {
                        "type": "string",
                        "format": "binary",
                        "description": "optional: a known up track as CSV (frame or time_s; x, y, "
                        "z or pitch_deg, roll_deg), used instead of an estimate",
                    },
                },
            }
        }
    },
}
"""The OpenAPI request body of ``POST /video``."""


class _Parts:
    """What the multipart parser found: each part's field name and bytes, within limits.
    ``files``: the file fields, each with its byte limit and where its bytes go (a file open
    for writing, or None: kept in memory)."""

    def __init__(self, files: dict[str, tuple[int, BinaryIO | None]]) -> None:
        self.files = files
        self.sizes = dict.fromkeys(files, 0)
        self.parts: list[tuple[str | None, bytearray]] = []
        self._field, self._value = bytearray(), bytearray()
        self._headers: dict[str, bytes] = {}

    def callbacks(self) -> dict:
        return {
            "on_part_begin": self._begin,
            "on_header_field": lambda data, start, end: self._field.extend(data[start:end]),
            "on_header_value": lambda data, start, end: self._value.extend(data[start:end]),
            "on_header_end": self._header_end,
            "on_headers_finished": self._headers_finished,
            "on_part_data": self._data,
        }

    def _begin(self) -> None:
        self._headers = {}

    def _header_end(self) -> None:
        self._headers[self._field.decode("latin-1").lower()] = bytes(self._value)
        self._field, self._value = bytearray(), bytearray()

    def _headers_finished(self) -> None:
        _, options = parse_options_header(self._headers.get("content-disposition", b""))
        name = options.get(b"name")
        self.parts.append((None if name is None else name.decode("latin-1"), bytearray()))
        if len(self.parts) > MAX_FIELDS + 1:
            raise InputError("invalid_request", f"at most {MAX_FIELDS + 1} form fields")

    def _data(self, data: bytes, start: int, end: int) -> None:
        name, value = self.parts[-1]
        if name in self.files:
            limit, sink = self.files[name]
            self.sizes[name] += end - start
            if self.sizes[name] > limit:
                raise InputError("upload_too_large", f"upload is over the limit of {limit} bytes")
            if sink is not None:
                sink.write(data[start:end])
            else:
                value.extend(data[start:end])
            return
        value.extend(data[start:end])
        if len(value) > MAX_FIELD_BYTES:
            raise InputError(
                "invalid_request", f"form field {name!r} is over {MAX_FIELD_BYTES} bytes"
            )

    def named(self, name: str) -> list[bytearray]:
        """The values of the parts named ``name`` (empty for a file streamed to its sink)."""
        return [value for part, value in self.parts if part == name]


async def _parse(request: Request, parts: _Parts, max_bytes: int, field: str) -> None:
    """Parse the body into ``parts``; ``max_bytes``: the largest file it may carry."""
    content_type, options = parse_options_header(request.headers.get("content-type", ""))
    boundary = options.get(b"boundary")
    if content_type != b"multipart/form-data" or not boundary:
        raise InputError(
            "invalid_request", f"send the {field} as multipart/form-data in a field named {field!r}"
        )
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > max_bytes + ENVELOPE_BYTES:
        raise InputError("upload_too_large", f"upload is over the limit of {max_bytes} bytes")
    try:
        parser = MultipartParser(boundary, parts.callbacks(), max_size=max_bytes + ENVELOPE_BYTES)
        async for chunk in request.stream():
            if parser.write(chunk) != len(chunk):
                raise InputError(
                    "upload_too_large", f"upload is over the limit of {max_bytes} bytes"
                )
        parser.finalize()
    except MultipartParseError as exc:
        raise InputError("invalid_request", f"malformed multipart body: {exc}") from exc


async def read_upload(request: Request, max_bytes: int) -> bytes:
    """The bytes of the body's ``image`` field; ``InputError`` ``upload_too_large`` past
    ``max_bytes``, ``invalid_request`` for a body that is not one such form."""
    parts = _Parts({IMAGE_FIELD: (max_bytes, None)})
    await _parse(request, parts, max_bytes, IMAGE_FIELD)
    images = parts.named(IMAGE_FIELD)
    if len(images) != 1:
        raise InputError("invalid_request", f"one field 'image' is needed; got {len(images)}")
    return bytes(images[0])


async def read_video_upload(request: Request, max_bytes: int, sink: BinaryIO) -> bytes | None:
    """Stream the body's ``video`` field into ``sink`` and return its ``track`` field's bytes
    (None without one); errors as ``read_upload``'s, ``max_bytes`` the video's limit."""
    parts = _Parts({VIDEO_FIELD: (max_bytes, sink), TRACK_FIELD: (MAX_TRACK_BYTES, None)})
    await _parse(request, parts, max_bytes, VIDEO_FIELD)
    videos, tracks = parts.named(VIDEO_FIELD), parts.named(TRACK_FIELD)
    if len(videos) != 1 or parts.sizes[VIDEO_FIELD] == 0:
        raise InputError("invalid_request", "one non-empty field 'video' is needed")
    if len(tracks) > 1:
        raise InputError("invalid_request", "at most one field 'track'")
    return bytes(tracks[0]) if tracks else None
