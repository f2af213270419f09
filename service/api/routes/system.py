"""Liveness, readiness, metrics and the loaded models."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import PlainTextResponse

from service.api.resources import API_KEY, ResourcesDep
from service.api.routes.common import ERROR_RESPONSES
from service.api.schemas import HealthResponse

router = APIRouter()


@router.get("/healthz", response_model=HealthResponse)
async def healthz() -> HealthResponse:
    """Liveness: the process answers."""
    return HealthResponse(status="ok")


@router.get("/readyz", response_model=HealthResponse, responses={503: ERROR_RESPONSES[503]})
async def readyz(resources: ResourcesDep) -> HealthResponse:
    """Readiness: the models are loaded and warmed up."""
    return HealthResponse(status="ready")


@router.get(
    "/metrics",
    response_class=PlainTextResponse,
    dependencies=API_KEY,
    responses={  # the error is JSON, unlike the metrics themselves
        401: {
            "description": ERROR_RESPONSES[401]["description"],
            "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/ErrorResponse"}}
            },
        }
    },
)
async def metrics(resources: ResourcesDep) -> str:
    """Prometheus text: request counts and latencies, inference time per model."""
    return resources.metrics.render()


@router.get("/models", dependencies=API_KEY, responses={401: ERROR_RESPONSES[401]})
async def models(resources: ResourcesDep) -> dict:
    """The manifests of the loaded models."""
    return resources.engine.manifests()
