"""Prometheus text metrics: request counts, request latencies, inference time per model."""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Callable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

LATENCY_BUCKETS_S = (0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)


class Histogram:
    """A cumulative-bucket histogram in seconds."""

    def __init__(self) -> None:
        self.counts = [0] * len(LATENCY_BUCKETS_S)
        self.total = 0
        self.sum = 0.0

    def observe(self, seconds: float) -> None:
        for index, bound in enumerate(LATENCY_BUCKETS_S):
            if seconds <= bound:
                self.counts[index] += 1
        self.total += 1
        self.sum += seconds


class Metrics:
    """Thread-safe counters and histograms, rendered by ``render``."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.requests: dict[tuple[str, int], int] = defaultdict(int)
        self.latency: dict[str, Histogram] = defaultdict(Histogram)
        self.inference: dict[str, Histogram] = defaultdict(Histogram)
        self.rejected = 0

    def record_request(self, path: str, status: int, seconds: float) -> None:
        with self._lock:
            self.requests[(path, status)] += 1
            self.latency[path].observe(seconds)
            self.rejected += status == 503

    def record_inference(self, model: str, seconds: float) -> None:
        with self._lock:
            self.inference[model].observe(seconds)

    def render(self) -> str:
        """The Prometheus text exposition format (version 0.0.4)."""
        lines = [
            "# HELP upright360_requests_total HTTP requests by path and status.",
            "# TYPE upright360_requests_total counter",
        ]
        with self._lock:
            for (path, status), count in sorted(self.requests.items()):
                lines.append(
                    f'upright360_requests_total{{path="{path}",status="{status}"}} {count}'
                )
            lines += _histogram(
                "upright360_request_seconds", "path", self.latency, "Request latency in seconds."
            )
            lines += _histogram(
                "upright360_inference_seconds",
                "model",
                self.inference,
                "Model inference time in seconds.",
            )
            lines += [
                "# HELP upright360_rejected_total Requests refused with 503 (queue full).",
                "# TYPE upright360_rejected_total counter",
                f"upright360_rejected_total {self.rejected}",
            ]
        return "\n".join(lines) + "\n"


class RequestMetricsMiddleware:
    """ASGI middleware that records every HTTP request's path, status and seconds until its
    response was sent, in the ``Metrics`` that ``metrics()`` returns (None: not ready yet).

    Pure ASGI: the response passes through untouched (Starlette's ``BaseHTTPMiddleware``
    re-streams every body, which costs CPU on multi-megabyte depth answers).
    """

    def __init__(self, app: ASGIApp, metrics: Callable[[], Metrics | None]) -> None:
        self.app = app
        self.metrics = metrics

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
                metrics.record_request(scope["path"], status, time.perf_counter() - start)


def _histogram(name: str, label: str, data: dict[str, Histogram], help_text: str) -> list[str]:
    lines = [f"# HELP {name} {help_text}", f"# TYPE {name} histogram"]
    for key, hist in sorted(data.items()):
        for bound, count in zip(LATENCY_BUCKETS_S, hist.counts, strict=True):
            lines.append(f'{name}_bucket{{{label}="{key}",le="{bound}"}} {count}')
        lines.append(f'{name}_bucket{{{label}="{key}",le="+Inf"}} {hist.total}')
        lines.append(f'{name}_sum{{{label}="{key}"}} {hist.sum:.6f}')
        lines.append(f'{name}_count{{{label}="{key}"}} {hist.total}')
    return lines
