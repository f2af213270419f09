"""``POST /depth``: depth of a panorama as given (no alignment)."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from service.api.resources import API_KEY, ResourcesDep
from service.api.responses import DEPTH_MEDIA_TYPES, encode_depth
from service.api.routes.common import DEPTH_MODEL_QUERY, ERROR_RESPONSES, timed_decode
from service.api.uploads import REQUEST_BODY, read_upload

router = APIRouter(dependencies=API_KEY)


@router.post(
    "/depth",
    openapi_extra={"requestBody": REQUEST_BODY},
    response_class=Response,
    responses={
        **ERROR_RESPONSES,
        200: {
            "content": {media_type: {} for media_type in DEPTH_MEDIA_TYPES.values()},
            "description": "depth of the image as given, input size",
        },
    },
)
async def depth(
    resources: ResourcesDep,
    request: Request,
    depth_format: str = Query(
        "exr",
        alias="format",
        pattern="^(exr|png16|npy)$",
        description="exr (float32 m, channel Y), png16 (mm) or npy",
    ),
    depth_model: str | None = DEPTH_MODEL_QUERY,
) -> Response:
    """Depth of the panorama as given (no alignment), along the ray, input size; the header
    ``X-Depth-Unit`` says whether it is metres (the model's manifest says ``metric``),
    ``X-Depth-Model`` which model answered. A model that needs gravity (an affine one's
    floor, a perspective one's upright views) takes the panorama as level."""
    data = await read_upload(request, resources.settings.max_upload_bytes)
    engine = resources.engine
    name = depth_model or engine.default_depth
    unit = engine.depth_unit(name)  # an unknown name fails here, before the work

    def work() -> Response:
        decoded, _ = timed_decode(data, resources.settings.decode_limits())
        prediction = engine.estimate_depth(decoded.image, decoded.valid, name)
        resources.metrics.record_inference(name, prediction.inference_ms / 1000)
        body = encode_depth(prediction.depth, depth_format, resources.settings.exr_mantissa_bits)
        headers = {"X-Depth-Unit": unit, "X-Depth-Model": name}
        if decoded.notes:
            headers["X-Input-Notes"] = "; ".join(decoded.notes)
        return Response(body, media_type=DEPTH_MEDIA_TYPES[depth_format], headers=headers)

    return await resources.pool.run(work)
