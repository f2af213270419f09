"""A bounded inference pool: work runs off the event loop, and a full queue answers 503."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

from service.api.errors import ApiError

T = TypeVar("T")


class InferencePool:
    """``workers`` threads; at most ``workers + max_queue`` requests admitted at once."""

    def __init__(self, workers: int, max_queue: int, retry_after_s: int) -> None:
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="inference")
        self._slots = threading.BoundedSemaphore(workers + max_queue)
        self._retry_after = retry_after_s

    async def run(self, fn: Callable[..., T], *args: object) -> T:
        """Run ``fn(*args)`` in a worker thread; ``ApiError(503)`` when no slot is free."""
        if not self._slots.acquire(blocking=False):
            raise ApiError(
                503,
                "busy",
                "the server is at capacity; retry later",
                headers={"Retry-After": str(self._retry_after)},
            )
        try:
            return await asyncio.get_running_loop().run_in_executor(self._executor, fn, *args)
        finally:
            self._slots.release()

    def shutdown(self) -> None:
        self._executor.shutdown(wait=True, cancel_futures=True)
