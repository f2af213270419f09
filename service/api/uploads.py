"""Reading the uploaded image: a ``multipart/form-data`` body with one file field ``image``.

The body is parsed as it streams in (python-multipart), in memory: nothing a caller sends is
ever written to disk. It is refused (413 ``upload_too_large``) as soon as it passes the byte
limit, or before reading when its ``Content-Length`` says so: the one place where the upload
size is checked. Besides ``image`` a body may carry at most ``MAX_FIELDS`` small fields of at
most ``MAX_FIELD_BYTES`` each (ignored); anything else is 422 ``invalid_request``.
"""

from __future__ import annotations

from fastapi import Request
from python_multipart.multipart import MultipartParseError, MultipartParser, parse_options_header

from service.errors import InputError

IMAGE_FIELD = "image"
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


class _Parts:
    """What the multipart parser found: each part's field name and bytes, within limits."""

    def __init__(self, max_image_bytes: int) -> None:
        self.max_image_bytes = max_image_bytes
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
        value.extend(data[start:end])
        if name == IMAGE_FIELD and len(value) > self.max_image_bytes:
            raise InputError(
                "upload_too_large", f"upload is over the limit of {self.max_image_bytes} bytes"
            )
        if name != IMAGE_FIELD and len(value) > MAX_FIELD_BYTES:
            raise InputError(
                "invalid_request", f"form field {name!r} is over {MAX_FIELD_BYTES} bytes"
            )


async def read_upload(request: Request, max_bytes: int) -> bytes:
    """The bytes of the body's ``image`` field; ``InputError`` ``upload_too_large`` past
    ``max_bytes``, ``invalid_request`` for a body that is not one such form."""
    content_type, options = parse_options_header(request.headers.get("content-type", ""))
    boundary = options.get(b"boundary")
    if content_type != b"multipart/form-data" or not boundary:
        raise InputError(
            "invalid_request", "send the image as multipart/form-data in a field named 'image'"
        )
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > max_bytes + ENVELOPE_BYTES:
        raise InputError("upload_too_large", f"upload is over the limit of {max_bytes} bytes")
    parts = _Parts(max_bytes)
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
    images = [value for name, value in parts.parts if name == IMAGE_FIELD]
    if len(images) != 1:
        raise InputError("invalid_request", f"one field 'image' is needed; got {len(images)}")
    return bytes(images[0])
