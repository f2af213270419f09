"""Reading an upload, refusing it (413) as soon as it passes the byte limit: the one place
where the upload size is checked."""

from __future__ import annotations

from fastapi import UploadFile

from service.errors import InputError

CHUNK_BYTES = 1 << 20


async def read_upload(upload: UploadFile, max_bytes: int) -> bytes:
    """The upload's bytes; ``InputError("upload_too_large")`` past ``max_bytes``."""
    chunks, size = [], 0
    while chunk := await upload.read(CHUNK_BYTES):
        size += len(chunk)
        if size > max_bytes:
            raise InputError("upload_too_large", f"upload is over the limit of {max_bytes} bytes")
        chunks.append(chunk)
    return b"".join(chunks)
