"""API errors: an HTTP status, a stable machine-readable code and a human message.

The domain raises ``service.errors.InputError`` with a code; ``INPUT_STATUS`` is the one place
where a code gets its HTTP status. Every error body is ``{"error": {"code", "message"}}``.
"""

from __future__ import annotations

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException
from starlette.routing import Match

from service.errors import InputError

INPUT_STATUS = {
    "upload_too_large": 413,
    "image_too_large": 413,
    "image_too_small": 422,
    "unsupported_format": 415,
    "empty_upload": 422,
    "not_equirectangular": 422,
    "corrupt_image": 422,
    "invalid_upright": 422,
    "invalid_cropped_area": 422,
    "invalid_request": 422,
    "unknown_depth_model": 422,
    "corrupt_video": 422,
    "no_video": 422,
    "empty_video": 422,
    "video_too_large": 413,
    "video_too_long": 413,
    "video_too_small": 422,
    "unsupported_projection": 422,
    "unsupported_audio": 422,
    "invalid_track": 422,
}


class ApiError(Exception):
    """An answer other than success that only the API knows (busy, not ready)."""

    def __init__(
        self, status: int, code: str, message: str, headers: dict[str, str] | None = None
    ) -> None:
        super().__init__(message)
        self.status, self.code, self.message, self.headers = status, code, message, headers


def error_body(code: str, message: str) -> dict:
    """The JSON body of every error response."""
    return {"error": {"code": code, "message": message}}


async def api_error_handler(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, ApiError)
    return JSONResponse(error_body(exc.code, exc.message), exc.status, headers=exc.headers)


async def input_error_handler(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, InputError)
    return JSONResponse(error_body(exc.code, exc.message), INPUT_STATUS.get(exc.code, 422))


async def validation_error_handler(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    details = "; ".join(
        f"{'.'.join(str(p) for p in e.get('loc', ()))}: {e.get('msg', '')}" for e in exc.errors()
    )
    return JSONResponse(error_body("invalid_request", details or "invalid request"), 422)


async def http_error_handler(request: Request, exc: Exception) -> JSONResponse:
    """Starlette's own answers (404 unknown path, 405 wrong method) in the error body; a 405's
    ``Allow`` lists the methods of every route of the path (Starlette names the first's)."""
    assert isinstance(exc, HTTPException)
    code = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
    headers = getattr(exc, "headers", None)
    if exc.status_code == 405:
        methods = [
            method
            for method in ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE")
            if any(
                route.matches({**request.scope, "method": method})[0] == Match.FULL
                for route in request.app.router.routes
            )
        ]
        headers = {**(headers or {}), "Allow": ", ".join(methods)}
    return JSONResponse(error_body(code, str(exc.detail)), exc.status_code, headers=headers)


async def unexpected_error_handler(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse(error_body("internal_error", f"internal error: {type(exc).__name__}"), 500)
