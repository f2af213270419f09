"""``POST /pipeline``: align, estimate depth, de-rotate (paper Eq. 2)."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from service.api.resources import API_KEY, ResourcesDep
from service.api.responses import (
    EXR_MEDIA_TYPE,
    GLB_MEDIA_TYPE,
    MAX_PLY_POINTS,
    MEDIA_TYPES,
    PLY_MEDIA_TYPE,
    aligned_file,
    exr_attributes,
    multipart_body,
    pipeline_response,
    point_cloud,
    scene_mesh,
)
from service.api.routes.common import (
    AUGMENT_QUERY,
    DEPTH_MODEL_QUERY,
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
    PipelineResponse,
    PointFrame,
)
from service.api.uploads import REQUEST_BODY, read_upload
from service.errors import InputError
from service.geometry import mesh
from service.io import codecs
from service.pipeline.engine import PipelineOptions, UprightOptions, parse_upright_vector
from service.pipeline.photo_sphere import metadata_pose

router = APIRouter(dependencies=API_KEY)


@router.post(
    "/pipeline",
    openapi_extra={"requestBody": REQUEST_BODY},
    response_model=PipelineResponse,
    responses={
        **ERROR_RESPONSES,
        200: {
            "content": {"multipart/mixed": {}},
            "description": "JSON, or with output=multipart a multipart/mixed body of three "
            "parts: this JSON without the base64 data, the aligned image, the depth EXR",
        },
    },
)
async def pipeline(
    resources: ResourcesDep,
    request: Request,
    threshold_deg: float = Query(None, ge=0, le=180, description="psi (default: settings)"),
    derotate: bool = Query(True, description="rotate the depth back onto the input"),
    image_format: ImageFormat = Query("jpeg", description="format of the aligned image"),
    upright: str | None = Query(None, description="the caller's up vector 'x,y,z' (an IMU)"),
    model: ModelChoice = MODEL_QUERY,
    augment: bool = AUGMENT_QUERY,
    refine: bool = REFINE_QUERY,
    orientation: Orientation = ORIENTATION_QUERY,
    metadata: MetadataUse = METADATA_QUERY,
    metric: bool = Query(
        True, description="depth in metres from the floor below the camera (else relative)"
    ),
    camera_height_m: float = Query(
        None, gt=0, le=10, description="the camera's height above the floor (default: settings)"
    ),
    output: str = Query("json", pattern="^(json|multipart)$"),
    ply: PointFrame | None = Query(
        None,
        description="with output=multipart, a fourth part: the PLY point cloud (at most "
        f"{MAX_PLY_POINTS} points) in the camera's frame or the gravity-aligned one",
    ),
    glb: bool = Query(
        False,
        description="with output=multipart, a last part: the depth as a textured glTF mesh "
        "(model/gltf-binary), upright in the gravity-aligned frame (glTF's +Y up), camera at "
        "the origin, metres where depth_metric",
    ),
    glb_columns: int = Query(
        mesh.DEFAULT_COLUMNS,
        ge=2,
        le=mesh.MAX_COLUMNS,
        description="the mesh's quads around the sphere (rows: half as many): at most "
        "2 x columns x columns / 2 triangles",
    ),
    depth_model: str | None = DEPTH_MODEL_QUERY,
) -> Response:
    """Align, estimate depth, and de-rotate it: D = R^-1(f_d(R(I, f_u(I))), f_u(I))."""
    data = await read_upload(request, resources.settings.max_upload_bytes)
    settings = resources.settings
    psi = settings.default_threshold_deg if threshold_deg is None else threshold_deg
    if (ply is not None or glb) and output != "multipart":
        raise InputError("invalid_request", "ply and glb need output=multipart")
    height = settings.camera_height_m if camera_height_m is None else camera_height_m
    name = depth_model or resources.engine.default_depth
    resources.engine.depth_model(name)  # an unknown name fails here, before the work
    options = PipelineOptions(
        UprightOptions(model, augment, refine, orientation, metadata),
        psi,
        derotate,
        parse_upright_vector(upright),
        height if metric else None,
        name,
    )

    def work() -> Response:
        decoded, decode_ms = timed_decode(data, settings.decode_limits())
        pose = metadata_pose(decoded.metadata.photo_sphere)
        result = resources.engine.run_pipeline(decoded.image, options, pose, decoded.valid)
        if result.upright is not None:
            resources.metrics.record_inference(model, result.timings_ms["upright"] / 1000)
        resources.metrics.record_inference(name, result.timings_ms["depth"] / 1000)
        aligned, notes = aligned_file(
            decoded,
            result.aligned_image,
            result.output_vector,
            image_format,
            settings.keep_location,
        )
        decoded.notes.extend(notes)
        exr = codecs.encode_depth_exr(
            result.depth, settings.exr_mantissa_bits, exr_attributes(result)
        )
        inline = output == "json"
        body = pipeline_response(
            decoded,
            result,
            psi,
            decode_ms,
            image_format,
            aligned if inline else None,
            exr if inline else None,
        )
        if inline:
            return Response(body.model_dump_json(), media_type="application/json")
        parts = [
            ("application/json", body.model_dump_json().encode()),
            (MEDIA_TYPES[image_format], aligned),
            (EXR_MEDIA_TYPE, exr),
        ]
        if ply is not None:
            parts.append((PLY_MEDIA_TYPE, point_cloud(decoded.image, result, ply)))
        if glb:
            parts.append((GLB_MEDIA_TYPE, scene_mesh(decoded.image, result, glb_columns)))
        content, content_type = multipart_body(parts)
        return Response(content, media_type=content_type)

    return await resources.pool.run(work)
