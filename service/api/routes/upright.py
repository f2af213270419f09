"""``POST /upright``: the up vector of a panorama, or the panorama aligned with it."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from service.api.resources import API_KEY, ResourcesDep
from service.api.responses import MEDIA_TYPES, aligned_file, upright_response
from service.api.routes.common import ERROR_RESPONSES, METADATA_QUERY, timed_decode
from service.api.schemas import (
    ImageFormat,
    MetadataUse,
    ModelChoice,
    Orientation,
    UprightResponse,
)
from service.api.uploads import REQUEST_BODY, read_upload
from service.pipeline.engine import UprightOptions
from service.pipeline.orientation import DEFAULT_ORIENTATION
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
    model: ModelChoice = Query("vectorup"),
    augment: bool = Query(True, description="test-time augmentation: 16 horizon views"),
    refine: bool = Query(True, description="sharpen with vanishing points of line segments"),
    orientation: Orientation = Query(
        DEFAULT_ORIENTATION,
        description="the prior over the camera's pose: upright (level or handheld captures; "
        "may abstain) or any (ceiling mounts, drones, tumbling cameras)",
    ),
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
        v, _ = engine.upright_source(options, None, pose)
        result = None
        if v is None:
            result = engine.estimate_upright(decoded.image, options, pose=pose, valid=decoded.valid)
            resources.metrics.record_inference(model, result.timings_ms["upright"] / 1000)
        body = upright_response(decoded, result, decode_ms, v)
        if output == "json":
            return Response(body.model_dump_json(), media_type="application/json")
        abstained = result is not None and result.abstained
        up = np.asarray(body.upright)
        aligned = decoded.image if abstained else engine.align(decoded.image, up)
        content, _ = aligned_file(
            decoded,
            aligned,
            None if abstained else np.array([0.0, 0.0, 1.0]),
            image_format,
            resources.settings.keep_location,
        )
        return Response(
            content,
            media_type=MEDIA_TYPES[image_format],
            headers={
                "X-Upright": ",".join(f"{x:.6f}" for x in body.upright),
                "X-Tilt-Deg": f"{body.tilt_deg:.4f}",
                "X-Abstained": "true" if abstained else "false",
                "X-Upright-Source": body.source,
            },
        )

    return await resources.pool.run(work)
