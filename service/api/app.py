"""The FastAPI app: the routers, the error handlers, the metrics middleware, and the models
loaded once at startup (lifespan) and warmed up; the app reports ready only after that. CPU
work runs in ``InferencePool`` threads."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException

from service import __version__
from service.api import errors
from service.api.metrics import Metrics, RequestMetricsMiddleware
from service.api.resources import load_resources
from service.api.routes import ROUTERS
from service.api.routes.page import WEB
from service.api.settings import Settings
from service.errors import InputError


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app; ``settings`` default to the environment's."""
    settings = settings or Settings()
    metrics = Metrics(settings.prometheus_multiproc_dir)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.resources = load_resources(settings, metrics)
        yield
        app.state.resources.close()

    app = FastAPI(
        title="upright360",
        version=__version__,
        description="Gravity alignment and rotation-aware depth for 360° panoramas.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.add_exception_handler(errors.ApiError, errors.api_error_handler)
    app.add_exception_handler(InputError, errors.input_error_handler)
    app.add_exception_handler(RequestValidationError, errors.validation_error_handler)
    app.add_exception_handler(HTTPException, errors.http_error_handler)
    app.add_exception_handler(Exception, errors.unexpected_error_handler)
    for router in ROUTERS:
        app.include_router(router)
    app.mount("/static", StaticFiles(directory=WEB), name="static")

    def ready_metrics() -> Metrics | None:
        return metrics if getattr(app.state, "resources", None) else None

    paths = {route.path for router in ROUTERS for route in router.routes}
    app.add_middleware(RequestMetricsMiddleware, metrics=ready_metrics, paths=paths)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Content-Type", "X-API-Key"],
        )
    return app
