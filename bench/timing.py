"""Timing helper shared by the benchmark scripts."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_ms(
    fn: Callable[[], object], repeats: int, clock: Callable[[], float] = time.perf_counter
) -> float:
    """Median time of ``fn`` in milliseconds over ``repeats`` runs after one warm-up: wall
    time, or with ``clock=time.process_time`` this process's CPU time (every thread's), which
    a machine shared with other work inflates less."""
    fn()
    times = []
    for _ in range(repeats):
        start = clock()
        fn()
        times.append((clock() - start) * 1000.0)
    return statistics.median(times)
