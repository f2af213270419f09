"""What the estimating routes share: the documented error answers, the upright estimate's
query options and the timed decode."""

from __future__ import annotations

import time

from fastapi import Query

from service.api.schemas import ErrorResponse
from service.io.decode import DecodedImage, DecodeLimits, decode_panorama
from service.pipeline.orientation import DEFAULT_ORIENTATION
from service.pipeline.photo_sphere import DEFAULT_METADATA_USE

UNAUTHORIZED = "an API key is configured and X-API-Key is missing or wrong"


def error_responses(descriptions: dict[int, str]) -> dict[int, dict]:
    """OpenAPI ``responses`` of error statuses, each an ``ErrorResponse`` so described."""
    return {
        status: {"model": ErrorResponse, "description": text}
        for status, text in descriptions.items()
    }


ERROR_RESPONSES = error_responses(
    {
        401: UNAUTHORIZED,
        413: "upload or image too large",
        415: "unsupported image format",
        422: "corrupt image, not 2:1, or invalid option",
        503: "busy (Retry-After) or not ready",
    }
)


MODEL_QUERY = Query("vectorup")
AUGMENT_QUERY = Query(True, description="test-time augmentation: 16 horizon views")
REFINE_QUERY = Query(True, description="sharpen with vanishing points of line segments")
ORIENTATION_QUERY = Query(
    DEFAULT_ORIENTATION,
    description="the prior over the camera's pose: upright (level or handheld captures; "
    "may abstain) or any (ceiling mounts, drones, tumbling cameras)",
)
METADATA_QUERY = Query(
    DEFAULT_METADATA_USE,
    description="the camera pose in the file's Photo Sphere XMP, if any: prior (the image "
    "decides, weighed by a prior centred on the pose), use (the pose as it is, no upright "
    "model), ignore",
)


DEPTH_MODEL_QUERY = Query(
    None,
    description="the depth model, by its name in GET /models (depth_models; default: the "
    "service's default, the bundled model unless configured otherwise)",
    max_length=200,
)


def timed_decode(data: bytes, limits: DecodeLimits) -> tuple[DecodedImage, float]:
    """``decode_panorama`` and the milliseconds it took."""
    start = time.perf_counter()
    decoded = decode_panorama(data, limits)
    return decoded, (time.perf_counter() - start) * 1000.0
