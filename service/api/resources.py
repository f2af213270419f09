"""What the app creates at startup and shares between requests, and the dependency that
hands it to the routes (503 ``not_ready`` until the models are loaded and warmed up)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import cv2
from fastapi import Depends, Request

from service.api.errors import ApiError
from service.api.metrics import Metrics
from service.api.pool import InferencePool
from service.api.settings import Settings
from service.geometry import resample
from service.io import codecs
from service.pipeline.engine import Engine


@dataclass
class Resources:
    """The settings, the engine (models and their threads), the bounded inference pool and
    the metrics."""

    settings: Settings
    engine: Engine
    pool: InferencePool
    metrics: Metrics

    def close(self) -> None:
        """End the pool's and the engine's threads."""
        self.pool.shutdown()
        self.engine.close()


def load_resources(settings: Settings, metrics: Metrics) -> Resources:
    """Load and warm up every model; ``RuntimeError`` naming the file on failure."""
    try:
        engine = Engine.load(
            settings.models_dir,
            settings.model_names(),
            settings.upright_threads,
            settings.depth_threads,
            settings.image_threads,
        )
    except ValueError as exc:
        raise RuntimeError(f"upright360 cannot start: {exc}") from exc
    codecs.set_exr_zip_level(settings.exr_zip_level)
    cv2.setNumThreads(resample.resolve_threads(settings.image_threads))  # OpenCV's, per call
    engine.warm_up()
    pool = InferencePool(settings.inference_workers, settings.max_queue, settings.retry_after_s)
    return Resources(settings, engine, pool, metrics)


def get_resources(request: Request) -> Resources:
    """The app's resources (a route dependency); ``ApiError`` 503 while they load."""
    resources = getattr(request.app.state, "resources", None)
    if resources is None:
        raise ApiError(503, "not_ready", "models are still loading")
    return resources


ResourcesDep = Annotated[Resources, Depends(get_resources)]
"""A route parameter that receives the app's resources."""
