"""What the app creates at startup and shares between requests, and the dependency that
hands it to the routes (503 ``not_ready`` until the models are loaded and warmed up)."""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from typing import Annotated

import cv2
from fastapi import Depends, Request, Security
from fastapi.security import APIKeyHeader

from service.api.errors import ApiError
from service.api.jobs import VideoJobs
from service.api.metrics import Metrics
from service.api.pool import InferencePool
from service.api.settings import Settings
from service.geometry import resample
from service.io import codecs
from service.pipeline.engine import Engine


@dataclass
class Resources:
    """The settings, the engine (models and their threads), the bounded inference pool, the
    metrics and the video jobs (their store and worker processes)."""

    settings: Settings
    engine: Engine
    pool: InferencePool
    metrics: Metrics
    jobs: VideoJobs

    def close(self) -> None:
        """End the video workers, the pool's and the engine's threads."""
        self.jobs.close()
        self.pool.shutdown()
        self.engine.close()


def load_resources(settings: Settings, metrics: Metrics) -> Resources:
    """Load and warm up every model; ``RuntimeError`` naming the file on failure."""
    try:
        engine = settings.load_engine(
            settings.upright_threads, settings.depth_threads, settings.image_threads
        )
    except ValueError as exc:
        raise RuntimeError(f"upright360 cannot start: {exc}") from exc
    metrics.record_providers(engine.providers)
    codecs.set_exr_zip_level(settings.exr_zip_level)
    codecs.set_exr_threads(settings.exr_threads)
    cv2.setNumThreads(resample.resolve_threads(settings.image_threads))  # OpenCV's, per call
    engine.warm_up()
    pool = InferencePool(settings.inference_workers, settings.max_queue, settings.retry_after_s)
    try:
        jobs = VideoJobs(settings, metrics)
    except OSError as exc:
        raise RuntimeError(f"upright360 cannot start: job_dir {settings.job_dir}: {exc}") from exc
    return Resources(settings, engine, pool, metrics, jobs)


def get_resources(request: Request) -> Resources:
    """The app's resources (a route dependency); ``ApiError`` 503 while they load."""
    resources = getattr(request.app.state, "resources", None)
    if resources is None:
        raise ApiError(503, "not_ready", "models are still loading")
    return resources


ResourcesDep = Annotated[Resources, Depends(get_resources)]
"""A route parameter that receives the app's resources."""


API_KEY_HEADER = APIKeyHeader(
    name="X-API-Key",
    auto_error=False,
    description="needed when the service is configured with UPRIGHT360_API_KEY",
)


def check_api_key(request: Request, key: str | None = Security(API_KEY_HEADER)) -> None:
    """401 ``unauthorized`` unless the settings' API key is unset or ``key`` equals it
    (compared in constant time)."""
    expected = request.app.state.settings.api_key
    if expected is None:
        return
    given = (key or "").encode()
    if not hmac.compare_digest(given, expected.get_secret_value().encode()):
        raise ApiError(401, "unauthorized", "a valid X-API-Key header is needed")


API_KEY = [Security(check_api_key)]
"""Route dependencies that require the API key (when one is configured)."""
