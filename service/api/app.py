"""The FastAPI app: routes parse, call the domain code, and shape the answer.

Models are loaded once at startup (lifespan) from ``Settings.models_dir`` and warmed up; the
app reports ready only after that. CPU work runs in ``InferencePool`` threads.
"""

from __future__ import annotations

import base64
import secrets
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

import numpy as np
from fastapi import FastAPI, File, Query, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, PlainTextResponse, Response

from service import __version__
from service.api import errors
from service.api.metrics import Metrics, RequestMetricsMiddleware
from service.api.pool import InferencePool
from service.api.schemas import (
    EncodedImage,
    ErrorResponse,
    HealthResponse,
    ImageFormat,
    InputInfo,
    ModelChoice,
    PipelineResponse,
    UprightResponse,
)
from service.api.settings import Settings
from service.geometry import resample, sphere
from service.geometry.vanishing import refinement_fields
from service.inference.depth import DepthEstimator
from service.inference.upright import UprightEstimator, vector_summary
from service.io import codecs
from service.io.decode import DecodedImage, check_size, decode_upload
from service.pipeline.depth import run_pipeline
from service.pipeline.upright import UprightResult, estimate_upright

ERROR_RESPONSES = {
    status: {"model": ErrorResponse, "description": text}
    for status, text in {
        413: "upload or image too large",
        415: "unsupported image format",
        422: "corrupt image, not 2:1, or invalid option",
        503: "busy (Retry-After) or not ready",
    }.items()
}
MEDIA_TYPES = {"jpeg": "image/jpeg", "png": "image/png"}
EXTENSIONS = {"jpeg": ".jpg", "png": ".png"}
EXR_MEDIA_TYPE = "image/x-exr"


@dataclass
class Resources:
    """What the app creates at startup and shares between requests."""

    settings: Settings
    estimators: dict[str, UprightEstimator]
    depth: DepthEstimator
    pool: InferencePool
    metrics: Metrics


def load_resources(settings: Settings) -> Resources:
    """Load and warm up every model; ``RuntimeError`` naming the file on failure."""
    try:
        estimators = {
            "vectorup": UprightEstimator.from_models_dir(
                settings.models_dir, settings.upright_model, settings.upright_threads
            ),
            "anglesup": UprightEstimator.from_models_dir(
                settings.models_dir, settings.angles_model, settings.upright_threads
            ),
        }
        depth = DepthEstimator.from_models_dir(
            settings.models_dir, settings.depth_model, settings.depth_threads
        )
    except ValueError as exc:
        raise RuntimeError(f"upright360 cannot start: {exc}") from exc
    codecs.set_exr_zip_level(settings.exr_zip_level)
    resample.set_image_threads(settings.image_threads)
    warm = np.zeros((64, 128, 3), np.uint8)
    for estimator in estimators.values():
        estimator.estimate(warm)
    depth.predict(warm)
    pool = InferencePool(settings.inference_workers, settings.max_queue, settings.retry_after_s)
    return Resources(settings, estimators, depth, pool, Metrics())


async def read_upload(upload: UploadFile, settings: Settings) -> bytes:
    """The upload's bytes, refusing (413) as soon as they pass the byte limit."""
    chunks, size = [], 0
    while chunk := await upload.read(1 << 20):
        size += len(chunk)
        if size > settings.max_upload_bytes:
            raise errors.ApiError(
                413,
                "upload_too_large",
                f"upload is over the limit of {settings.max_upload_bytes} bytes",
            )
        chunks.append(chunk)
    data = b"".join(chunks)
    check_size(data, settings)
    return data


def upright_fields(
    decoded: DecodedImage,
    v: np.ndarray,
    result: UprightResult | None,
    timings: dict[str, float],
) -> dict:
    """The fields shared by /upright and /pipeline for an up vector (estimated or given)."""
    estimate = result.estimate if result else None
    return {
        **vector_summary(v),
        "rotation": sphere.align_rotation(v).tolist(),
        "confidence": result.confidence if result else None,
        "spread_deg": estimate.spread_deg if estimate else None,
        "flipped_suspect": estimate.flipped_suspect if estimate else False,
        **refinement_fields(result.refinement if result else None),
        "model": estimate.model if estimate else "caller",
        "input": InputInfo(
            width=decoded.width, height=decoded.height, format=decoded.format, notes=decoded.notes
        ),
        "timings_ms": timings,
    }


def parse_vector(text: str | None) -> np.ndarray | None:
    """A caller's upright vector "x,y,z" (any length, normalised), or None; 422 if malformed."""
    if text is None:
        return None
    try:
        return sphere.as_unit_vector([float(x) for x in text.split(",")])
    except ValueError as exc:
        raise errors.ApiError(422, "invalid_upright", f"upright must be 'x,y,z': {exc}") from exc


def encoded(media_type: str, shape: tuple[int, ...], data: bytes | None) -> EncodedImage:
    """An ``EncodedImage``; ``data`` None leaves it empty (the bytes travel as a part)."""
    payload = "" if data is None else base64.b64encode(data).decode("ascii")
    return EncodedImage(media_type=media_type, width=shape[1], height=shape[0], data=payload)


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


def _encode_depth(depth: np.ndarray, depth_format: str, mantissa_bits: int) -> tuple[bytes, str]:
    if depth_format == "png16":
        return codecs.encode_depth_png16(depth), "image/png"
    if depth_format == "npy":
        return codecs.encode_depth_npy(depth), "application/x-npy"
    return codecs.encode_depth_exr(depth, mantissa_bits), EXR_MEDIA_TYPE


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app; ``settings`` default to the environment's."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.resources = load_resources(settings)
        yield
        app.state.resources.pool.shutdown()

    app = FastAPI(
        title="upright360",
        version=__version__,
        description="Gravity alignment and rotation-aware depth for 360° panoramas.",
        lifespan=lifespan,
    )
    app.add_exception_handler(errors.ApiError, errors.api_error_handler)
    app.add_exception_handler(RequestValidationError, errors.validation_error_handler)
    app.add_exception_handler(Exception, errors.unexpected_error_handler)

    def current_metrics() -> Metrics | None:
        resources = getattr(app.state, "resources", None)
        return None if resources is None else resources.metrics

    app.add_middleware(RequestMetricsMiddleware, metrics=current_metrics)

    def resources_of(request: Request) -> Resources:
        resources = getattr(request.app.state, "resources", None)
        if resources is None:
            raise errors.ApiError(503, "not_ready", "models are still loading")
        return resources

    @app.get("/healthz", response_model=HealthResponse)
    async def healthz() -> HealthResponse:
        """Liveness: the process answers."""
        return HealthResponse(status="ok")

    @app.get("/readyz", response_model=HealthResponse, responses={503: ERROR_RESPONSES[503]})
    async def readyz(request: Request) -> HealthResponse:
        """Readiness: the models are loaded and warmed up."""
        resources_of(request)
        return HealthResponse(status="ready")

    @app.get("/metrics", response_class=PlainTextResponse)
    async def metrics(request: Request) -> str:
        """Prometheus text: request counts and latencies, inference time per model."""
        return resources_of(request).metrics.render()

    @app.get("/models")
    async def models(request: Request) -> dict:
        """The manifests of the loaded models."""
        resources = resources_of(request)
        manifests = {name: e.manifest.to_json() for name, e in resources.estimators.items()}
        return {**manifests, "depth": resources.depth.manifest.to_json()}

    @app.post(
        "/upright",
        response_model=UprightResponse,
        responses={
            **ERROR_RESPONSES,
            200: {
                "content": {"image/jpeg": {}, "image/png": {}},
                "description": "the JSON below, or the aligned image with output=image",
            },
        },
    )
    async def upright(
        request: Request,
        image: UploadFile = File(description="equirectangular panorama, 2:1"),
        model: ModelChoice = Query("vectorup"),
        augment: bool = Query(True, description="test-time augmentation: 16 horizon views"),
        refine: bool = Query(True, description="sharpen with vanishing points of line segments"),
        output: str = Query(
            "json", pattern="^(json|image)$", description="json, or the aligned image itself"
        ),
        image_format: ImageFormat = Query("jpeg", description="format of output=image"),
    ) -> Response:
        """Estimate the upright vector; optionally return the gravity-aligned image."""
        resources = resources_of(request)
        data = await read_upload(image, resources.settings)
        estimator = resources.estimators[model]

        def work() -> Response:
            timings: dict[str, float] = {}
            start = time.perf_counter()
            decoded = decode_upload(data, resources.settings)
            timings["decode"] = (time.perf_counter() - start) * 1000
            result = estimate_upright(decoded.image, estimator, augment=augment, refine=refine)
            timings["upright"] = result.estimate.inference_ms
            timings["refine"] = result.refine_ms
            resources.metrics.record_inference(model, result.estimate.inference_ms / 1000)
            body = UprightResponse(**upright_fields(decoded, result.vector, result, timings))
            if output == "json":
                return JSONResponse(body.model_dump())
            aligned = resample.rotate(decoded.image, sphere.align_rotation(result.vector))
            encoded = codecs.encode_image(aligned, EXTENSIONS[image_format])
            return Response(
                encoded,
                media_type=MEDIA_TYPES[image_format],
                headers={
                    "X-Upright": ",".join(f"{x:.6f}" for x in result.vector),
                    "X-Tilt-Deg": f"{body.tilt_deg:.4f}",
                },
            )

        return await resources.pool.run(work)

    @app.post(
        "/depth",
        response_class=Response,
        responses={
            **ERROR_RESPONSES,
            200: {
                "content": {EXR_MEDIA_TYPE: {}, "image/png": {}, "application/x-npy": {}},
                "description": "depth of the image as given, input size",
            },
        },
    )
    async def depth(
        request: Request,
        image: UploadFile = File(description="equirectangular panorama, 2:1"),
        depth_format: str = Query(
            "exr",
            alias="format",
            pattern="^(exr|png16|npy)$",
            description="exr (float32 m, channel Y), png16 (mm) or npy",
        ),
    ) -> Response:
        """Depth of the panorama as given (no alignment), metres along the ray, input size."""
        resources = resources_of(request)
        data = await read_upload(image, resources.settings)

        def work() -> Response:
            decoded = decode_upload(data, resources.settings)
            prediction = resources.depth.predict(decoded.image)
            resources.metrics.record_inference("depth", prediction.inference_ms / 1000)
            body, media_type = _encode_depth(
                prediction.depth, depth_format, resources.settings.exr_mantissa_bits
            )
            headers = {"X-Depth-Unit": "metres along the ray; 0 = invalid"}
            if decoded.notes:
                headers["X-Input-Notes"] = "; ".join(decoded.notes)
            return Response(body, media_type=media_type, headers=headers)

        return await resources.pool.run(work)

    @app.post(
        "/pipeline",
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
        request: Request,
        image: UploadFile = File(description="equirectangular panorama, 2:1"),
        threshold_deg: float = Query(None, ge=0, le=180, description="psi (default: settings)"),
        derotate: bool = Query(True, description="rotate the depth back onto the input"),
        image_format: ImageFormat = Query("jpeg", description="format of the aligned image"),
        upright: str | None = Query(None, description="the caller's up vector 'x,y,z' (an IMU)"),
        model: ModelChoice = Query("vectorup"),
        augment: bool = Query(True, description="test-time augmentation: 16 horizon views"),
        refine: bool = Query(True, description="sharpen with vanishing points of line segments"),
        output: str = Query("json", pattern="^(json|multipart)$"),
    ) -> Response:
        """Align, estimate depth, and de-rotate it: D = R^-1(f_d(R(I, f_u(I))), f_u(I))."""
        resources = resources_of(request)
        data = await read_upload(image, resources.settings)
        caller_vector = parse_vector(upright)
        psi = resources.settings.default_threshold_deg if threshold_deg is None else threshold_deg

        def work() -> Response:
            start = time.perf_counter()
            decoded = decode_upload(data, resources.settings)
            decode_ms = (time.perf_counter() - start) * 1000
            result = run_pipeline(
                decoded.image,
                resources.estimators[model],
                resources.depth,
                threshold_deg=psi,
                derotate=derotate,
                upright=caller_vector,
                augment=augment,
                refine=refine,
            )
            if result.upright is not None:
                resources.metrics.record_inference(
                    model, result.upright.estimate.inference_ms / 1000
                )
            resources.metrics.record_inference("depth", result.timings_ms["depth"] / 1000)
            timings = {"decode": decode_ms, **result.timings_ms}
            aligned = codecs.encode_image(result.aligned_image, EXTENSIONS[image_format])
            exr = codecs.encode_depth_exr(result.depth, resources.settings.exr_mantissa_bits)
            inline = output == "json"
            body = PipelineResponse(
                **upright_fields(decoded, result.vector, result.upright, timings),
                applied=result.applied,
                derotated=result.derotated,
                threshold_deg=psi,
                aligned_image=encoded(
                    MEDIA_TYPES[image_format],
                    result.aligned_image.shape,
                    aligned if inline else None,
                ),
                depth=encoded(EXR_MEDIA_TYPE, result.depth.shape, exr if inline else None),
            )
            if inline:
                return JSONResponse(body.model_dump())
            parts = [
                ("application/json", body.model_dump_json().encode()),
                (MEDIA_TYPES[image_format], aligned),
                (EXR_MEDIA_TYPE, exr),
            ]
            content, content_type = multipart_body(parts)
            return Response(content, media_type=content_type)

        return await resources.pool.run(work)

    return app
