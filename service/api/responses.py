"""One response builder: a pipeline result becomes the API's JSON, for HTTP and the CLI alike.

Vectors are unit, in the frame of ``docs/conventions.md``; angles in degrees; timings in
milliseconds. Binary results travel base64 inside JSON (``EncodedImage``) or as parts of a
``multipart/mixed`` body.
"""

from __future__ import annotations

import base64
import math
import secrets

import numpy as np

from service.api.schemas import (
    AxisOpinions,
    DepthAlignment,
    EncodedImage,
    InputInfo,
    PipelineResponse,
    UprightResponse,
)
from service.geometry import mesh, pointcloud, sphere
from service.geometry.vanishing import Refinement
from service.io import codecs, metadata, pixels, xmp
from service.io.decode import DecodedImage
from service.pipeline.depth import PipelineResult
from service.pipeline.photo_sphere import metadata_pose, output_photo_sphere, pose_fields
from service.pipeline.upright import UprightResult

MEDIA_TYPES = {"jpeg": "image/jpeg", "png": "image/png", "webp": "image/webp"}
EXTENSIONS = {"jpeg": ".jpg", "png": ".png", "webp": ".webp"}
EXR_MEDIA_TYPE = "image/x-exr"
PLY_MEDIA_TYPE = "application/x-ply"
GLB_MEDIA_TYPE = "model/gltf-binary"
MAX_PLY_POINTS = 1 << 18
DEPTH_MEDIA_TYPES = {"exr": EXR_MEDIA_TYPE, "png16": "image/png", "npy": "application/x-npy"}


def vector_fields(v: np.ndarray) -> dict[str, float | list]:
    """``upright`` [x, y, z], ``tilt_deg``, ``pitch_deg``, ``roll_deg`` and ``rotation`` Q(v)
    of a unit up vector."""
    pitch, roll = sphere.vector_to_pitch_roll(v)
    return {
        "upright": [float(x) for x in v],
        "tilt_deg": sphere.tilt_deg(v),
        "pitch_deg": pitch,
        "roll_deg": roll,
        "rotation": sphere.align_rotation(v).tolist(),
    }


def refinement_fields(refinement: Refinement | None) -> dict[str, bool | int | str | None]:
    """``refined``, ``inliers`` and ``refine_reason`` (no refinement, because it was off or
    the caller gave the vector: False, 0, None)."""
    return {
        "refined": bool(refinement and refinement.refined),
        "inliers": refinement.inliers if refinement else 0,
        "refine_reason": refinement.reason if refinement else None,
    }


def axis_opinions(result: UprightResult | None) -> AxisOpinions | None:
    """What AxisUp and the views chose alone (``UprightResult.opinions``), or None."""
    opinions = result.opinions() if result else None
    if opinions is None:
        return None
    axis_up, views = opinions
    agree = None if views is None else not result.axis.disputed
    return AxisOpinions(
        axisup=axis_up.tolist(), views=None if views is None else views.tolist(), agree=agree
    )


def input_info(decoded: DecodedImage) -> InputInfo:
    """The upload as received, and what the service changed about it."""
    found = decoded.metadata.photo_sphere
    return InputInfo(
        width=decoded.width,
        height=decoded.height,
        format=decoded.format,
        notes=decoded.notes,
        photo_sphere=found,
        partial=decoded.valid is not None,
    )


def upright_fields(
    decoded: DecodedImage,
    v: np.ndarray,
    result: UprightResult | None,
    timings: dict,
    source: str = "image",
) -> dict:
    """The fields shared by /upright and /pipeline for an up vector (estimated, or given by
    the caller or the file: ``source``)."""
    estimate = result.estimate if result else None
    return {
        **vector_fields(v),
        "confidence": result.confidence if result else None,
        "spread_deg": estimate.spread_deg if estimate else None,
        "flipped_suspect": result.flipped_suspect if result else False,
        "axis_opinions": axis_opinions(result),
        **refinement_fields(result.refinement if result else None),
        "model": estimate.model if estimate else ("metadata" if source == "metadata" else "caller"),
        "orientation": result.orientation if result else None,
        "abstained": result.abstained if result else False,
        "abstain_reason": result.abstain_reason if result else None,
        **pose_fields(metadata_pose(decoded.metadata.photo_sphere), v, source),
        "input": input_info(decoded),
        "timings_ms": timings,
    }


def upright_response(
    decoded: DecodedImage,
    result: UprightResult | None,
    decode_ms: float,
    v: np.ndarray | None = None,
) -> UprightResponse:
    """The /upright answer: of an estimate, or (``result`` None) of the file's pose ``v``."""
    if result is None:
        fields = upright_fields(decoded, v, None, {"decode": decode_ms}, "metadata")
        return UprightResponse(**fields)
    timings = {"decode": decode_ms, **result.timings_ms}
    return UprightResponse(**upright_fields(decoded, result.vector, result, timings))


def aligned_file(
    decoded: DecodedImage,
    image: np.ndarray,
    output_vector: np.ndarray | None,
    image_format: str,
    keep_location: bool,
) -> tuple[bytes, list[str]]:
    """An aligned ``image`` encoded as ``image_format`` (``jpeg``, ``png``, ``webp``) with its
    metadata: the Photo Sphere XMP of the output (``photo_sphere.output_photo_sphere``; its up
    vector ``output_vector``), the input's EXIF (orientation 1; GPS only with
    ``keep_location``) and ICC profile. Returns the bytes and notes on what was not kept."""
    encoded_image = codecs.encode_image(image, EXTENSIONS[image_format])
    return with_metadata(
        decoded.metadata, encoded_image, image.shape, output_vector, image_format, keep_location
    )


def with_metadata(
    found: metadata.ImageMetadata,
    encoded_image: bytes,
    shape: tuple[int, ...],
    output_vector: np.ndarray | None,
    image_format: str,
    keep_location: bool,
) -> tuple[bytes, list[str]]:
    """The metadata of ``aligned_file`` (the input's: ``found``) written into an aligned
    image already encoded."""
    exif, note = metadata.output_exif(found.exif, keep_location)
    packet = xmp.write_packet(output_photo_sphere(found.photo_sphere, shape, output_vector))
    written = metadata.embed_metadata(encoded_image, image_format, exif, found.icc, packet)
    return written, [note] if note else []


def encoded(media_type: str, shape: tuple[int, ...], data: bytes | None) -> EncodedImage:
    """An ``EncodedImage``; ``data`` None leaves it empty (the bytes travel as a part)."""
    payload = "" if data is None else base64.b64encode(data).decode("ascii")
    return EncodedImage(media_type=media_type, width=shape[1], height=shape[0], data=payload)


def pipeline_response(
    decoded: DecodedImage,
    result: PipelineResult,
    threshold_deg: float,
    decode_ms: float,
    image_format: str,
    aligned: bytes | None,
    depth_exr: bytes | None,
) -> PipelineResponse:
    """The /pipeline answer; ``aligned`` and ``depth_exr`` None leave their ``data`` empty."""
    return PipelineResponse(
        **upright_fields(
            decoded,
            result.vector,
            result.upright,
            {"decode": decode_ms, **result.timings_ms},
            result.source,
        ),
        applied=result.applied,
        applied_reason=result.applied_reason,
        derotated=result.derotated,
        threshold_deg=threshold_deg,
        aligned_image=encoded(MEDIA_TYPES[image_format], result.aligned_image.shape, aligned),
        depth=encoded(EXR_MEDIA_TYPE, result.depth.shape, depth_exr),
        depth_metric=result.depth_metric,
        scale_source=result.scale.source,
        camera_height_m=result.scale.camera_height_m,
        floor_inlier_share=result.scale.floor_inlier_share,
        room_height_m=result.scale.room_height_m,
        room_height_plausible=result.scale.room_height_plausible,
        scale_reason=result.scale.reason,
        depth_model=result.depth_model,
        depth_alignment=alignment_fields(result),
    )


def alignment_fields(result: PipelineResult) -> DepthAlignment | None:
    """The answer's ``depth_alignment`` (``view_alignment.ViewAlignment``), or None."""
    alignment = result.alignment
    if alignment is None:
        return None
    return DepthAlignment(
        views=len(alignment.scales),
        pairs=alignment.pairs,
        scales=[float(a) for a in alignment.scales],
        shifts=[float(b) for b in alignment.shifts],
        shift_source=alignment.shift_source,
        floor_views=alignment.floor_views,
        overlap_residual=alignment.overlap_residual,
    )


def exr_attributes(result: PipelineResult) -> dict[str, object]:
    """The EXR header attributes of a pipeline's depth: ``depthUnit`` (``metre`` or
    ``relative``), ``depthScaleSource``, ``upVector`` (the input's, float32), ``rotationApplied``
    (Q(v), the identity where the panorama was not rotated) and ``depthFrame`` (``input`` or
    ``aligned``: the frame the depth is in)."""
    applied = sphere.align_rotation(result.vector) if result.applied else np.eye(3)
    return {
        "depthUnit": "metre" if result.depth_metric else "relative",
        "depthScaleSource": result.scale.source,
        "upVector": np.asarray(result.vector, np.float32),
        "rotationApplied": applied.astype(np.float32),
        "depthFrame": "aligned" if result.depth_in_aligned_frame else "input",
    }


def encode_depth(depth: np.ndarray, depth_format: str, mantissa_bits: int) -> bytes:
    """Depth in metres as ``exr`` (``mantissa_bits`` kept), ``png16`` (mm) or ``npy``."""
    if depth_format == "png16":
        return codecs.encode_depth_png16(depth)
    if depth_format == "npy":
        return codecs.encode_depth_npy(depth)
    return codecs.encode_depth_exr(depth, mantissa_bits)


def point_cloud(image: np.ndarray, result: PipelineResult, frame: str) -> bytes:
    """The pipeline's depth as a PLY point cloud in ``frame`` (``camera`` or ``gravity``),
    coloured by the image its depth is aligned with, every n-th pixel so that at most
    ``MAX_PLY_POINTS`` points remain."""
    in_aligned_frame = result.depth_in_aligned_frame
    colours = pixels.to_rgb8(result.aligned_image if in_aligned_frame else image)
    step = max(1, math.ceil(math.sqrt(result.depth.size / MAX_PLY_POINTS)))
    rotation = pointcloud.point_frame(result.vector, in_aligned_frame, frame)
    return pointcloud.encode_ply(result.depth, colours, rotation, step)


def gltf_scene(
    v: np.ndarray,
    depth: np.ndarray,
    colours: np.ndarray,
    in_aligned_frame: bool,
    vector_trusted: bool,
    columns: int,
) -> bytes:
    """A depth map (in the aligned frame or the input's, with up vector ``v``) and the image
    it belongs to as a textured glTF mesh (``geometry.mesh``): upright in the gravity-aligned
    frame where the vector is trusted, in the input's where the estimate abstained."""
    wanted = "gravity" if vector_trusted else "camera"
    rotation = pointcloud.point_frame(v, in_aligned_frame, wanted)
    return mesh.encode_glb(depth, pixels.to_rgb8(colours), columns, rotation)


def scene_mesh(image: np.ndarray, result: PipelineResult, columns: int) -> bytes:
    """The pipeline's depth as a glTF mesh (``gltf_scene``)."""
    in_aligned_frame = result.depth_in_aligned_frame
    colours = result.aligned_image if in_aligned_frame else image
    return gltf_scene(
        result.vector, result.depth, colours, in_aligned_frame, result.vector_trusted, columns
    )


def multipart_body(parts: list[tuple[str, bytes]]) -> tuple[bytes, str]:
    """A multipart/mixed body of (media type, bytes) parts; returns (body, content type)."""
    boundary = "upright360-" + secrets.token_hex(12)
    chunks = []
    for media_type, data in parts:
        chunks.append(f"--{boundary}\r\nContent-Type: {media_type}\r\n\r\n".encode())
        chunks.append(data)
        chunks.append(b"\r\n")
    chunks.append(f"--{boundary}--\r\n".encode())
    return b"".join(chunks), f"multipart/mixed; boundary={boundary}"
