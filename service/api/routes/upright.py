"""``POST /upright``: the up vector of a panorama, or the panorama aligned with it."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from service.api.resources import API_KEY, ResourcesDep
from service.api.responses import MEDIA_TYPES, aligned_file, upright_response
from service.api.routes.common import (
    AUGMENT_QUERY,
    ERROR_RESPONSES,
    METADATA_QUERY,
    MODEL_QUERY,
    ORIENTATION_QUERY,
    REFINE_QUERY,
    timed_decode,
)
from service.api.schemas import (
    ImageFormat,
    MetadataUse,
    ModelChoice,
    Orientation,
    UprightResponse,
)
from service.api.uploads import REQUEST_BODY, read_upload
from service.pipeline.engine import UprightOptions
from service.pipeline.photo_sphere import metadata_pose

router = APIRouter(dependencies=API_KEY)


@router.post(
    "/upright",
    openapi_extra={"requestBody": REQUEST_BODY},
    response_model=UprightResponse,
    responses={
        **ERROR_RESPONSES,
        200: {
            "content": {"image/jpeg": {}, "image/png": {}, "image/webp": {}},
            "description": "the JSON below, or the aligned image with output=image",
        },
    },
)
async def upright(
    resources: ResourcesDep,
    request: Request,
    model: ModelChoice = MODEL_QUERY,
    augment: bool = AUGMENT_QUERY,
    refine: bool = REFINE_QUERY,
    orientation: Orientation = ORIENTATION_QUERY,
    metadata: MetadataUse = METADATA_QUERY,
    output: str = Query(
        "json", pattern="^(json|image)$", description="json, or the aligned image itself"
    ),
    image_format: ImageFormat = Query("jpeg", description="format of output=image"),
) -> Response:
    """Estimate the upright vector; optionally return the gravity-aligned image."""
    data = await read_upload(request, resources.settings.max_upload_bytes)
    options = UprightOptions(model, augment, refine, orientation, metadata)
    engine = resources.engine

    def work() -> Response:
        decoded, decode_ms = timed_decode(data, resources.settings.decode_limits())
        pose = metadata_pose(decoded.metadata.photo_sphere)
        v, result = engine.answer_upright(decoded.image, options, pose, decoded.valid)
        if result is not None:
            resources.metrics.record_inference(model, result.timings_ms["upright"] / 1000)
        body = upright_response(decoded, result, decode_ms, v)
        if output == "json":
            return Response(body.model_dump_json(), media_type="application/json")
        aligned, up = engine.align_answer(decoded.image, v, result)
        keep_location = resources.settings.keep_location
        content, notes = aligned_file(decoded, aligned, up, image_format, keep_location)
        headers = {
            "X-Upright": ",".join(f"{x:.6f}" for x in body.upright),
            "X-Tilt-Deg": f"{body.tilt_deg:.4f}",
            "X-Abstained": "true" if body.abstained else "false",
            "X-Upright-Source": body.source,
        }
        if notes:  # what the image does not carry over, said where no JSON is sent
            headers["X-Upright-Notes"] = "; ".join(notes)
        return Response(content, media_type=MEDIA_TYPES[image_format], headers=headers)

    return await resources.pool.run(work)
