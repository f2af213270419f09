"""Prometheus metrics (``prometheus_client``): request counts and latencies, inference time
per model, requests refused with 503, the execution providers the models run on, and video
jobs ended with their frames and seconds.

With several worker processes (``upright360 serve --workers N``) the serve command points
``PROMETHEUS_MULTIPROC_DIR`` at a fresh folder before the workers start; each worker then
writes its values there and ``/metrics`` sums every worker's (prometheus_client's
multiprocess mode). Paths that are not routes of the app count as ``other``, so that random
URLs cannot grow the label set.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Sequence
from pathlib import Path

import prometheus_client
from prometheus_client import (
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
    multiprocess,
)
from starlette.types import ASGIApp, Message, Receive, Scope, Send

LATENCY_BUCKETS_S = (0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)
prometheus_client.disable_created_metrics()


class Metrics:
    """The service's metrics in a registry of their own; ``multiprocess_dir``: the folder of
    prometheus_client's multiprocess mode, or None for one process."""

    def __init__(self, multiprocess_dir: Path | None = None) -> None:
        self.multiprocess_dir = multiprocess_dir
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "upright360_requests",
            "HTTP requests by path and status.",
            ["path", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "upright360_request_seconds",
            "Request latency in seconds.",
            ["path"],
            buckets=LATENCY_BUCKETS_S,
            registry=self.registry,
        )
        self.inference = Histogram(
            "upright360_inference_seconds",
            "Model inference time in seconds.",
            ["model"],
            buckets=LATENCY_BUCKETS_S,
            registry=self.registry,
        )
        self.rejected = Counter(
            "upright360_rejected",
            "Requests refused with 503 (queue full).",
            registry=self.registry,
        )
        self.providers = Gauge(
            "upright360_execution_provider",
            "The ONNX Runtime execution providers the models run on: 1 for each, labelled with "
            "its rank in the order of preference (0 first).",
            ["provider", "rank"],
            registry=self.registry,
            multiprocess_mode="max",
        )
        self.video_jobs = Counter(
            "upright360_video_jobs",
            "Video jobs ended, by state (done, failed, cancelled).",
            ["state"],
            registry=self.registry,
        )
        self.video_frames = Counter(
            "upright360_video_frames", "Video frames levelled.", registry=self.registry
        )
        self.video_seconds = Histogram(
            "upright360_video_job_seconds",
            "Seconds a video job took from its start in a worker.",
            buckets=(1.0, 5.0, 15.0, 60.0, 300.0, 900.0, 3600.0),
            registry=self.registry,
        )

    def record_request(self, path: str, status: int, seconds: float) -> None:
        self.requests.labels(path, str(status)).inc()
        self.latency.labels(path).observe(seconds)
        if status == 503:
            self.rejected.inc()

    def record_inference(self, model: str, seconds: float) -> None:
        self.inference.labels(model).observe(seconds)

    def record_providers(self, providers: Sequence[str]) -> None:
        for rank, provider in enumerate(providers):
            self.providers.labels(provider, str(rank)).set(1)

    def record_video_job(self, state: str, frames: int, seconds: float) -> None:
        self.video_jobs.labels(state).inc()
        self.video_frames.inc(frames)
        self.video_seconds.observe(seconds)

    def render(self) -> str:
        """The Prometheus text exposition format, summed over every worker process."""
        if self.multiprocess_dir is None:
            return generate_latest(self.registry).decode()
        registry = CollectorRegistry()
        multiprocess.MultiProcessCollector(registry, path=str(self.multiprocess_dir))
        return generate_latest(registry).decode()


class RequestMetricsMiddleware:
    """ASGI middleware that records every HTTP request's path (one of ``paths``, else
    ``other``), status and seconds until its response was sent, in the ``Metrics`` that
    ``metrics()`` returns (None: not ready yet).

    Pure ASGI: the response passes through untouched (Starlette's ``BaseHTTPMiddleware``
    re-streams every body, which costs CPU on multi-megabyte depth answers).
    """

    def __init__(
        self, app: ASGIApp, metrics: Callable[[], Metrics | None], paths: Collection[str]
    ) -> None:
        self.app = app
        self.metrics = metrics
        self.paths = paths

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500  # what the server answers if the app raises before responding

        async def send_and_note_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_and_note_status)
        finally:
            metrics = self.metrics()
            if metrics is not None:
                path = scope["path"] if scope["path"] in self.paths else "other"
                metrics.record_request(path, status, time.perf_counter() - start)
