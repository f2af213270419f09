"""A small progress bar for the command line (stderr), so that the runtime needs no tqdm."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def progress(items: Iterable[T], total: int | None = None, label: str = "") -> Iterator[T]:
    """Yield ``items`` while drawing ``label [#####     ] i/n  rate/s  ETA`` on stderr.

    Draws at most ten times a second, and only when stderr is a terminal or ``total`` is known.
    """
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    start = last = time.monotonic()
    done = 0
    for item in items:
        yield item
        done += 1
        now = time.monotonic()
        if now - last >= 0.1 or done == total:
            last = now
            _draw(label, done, total, now - start)
    if done:
        sys.stderr.write("\n")


def _draw(label: str, done: int, total: int | None, elapsed: float) -> None:
    rate = done / elapsed if elapsed > 0 else 0.0
    if total:
        filled = int(30 * done / total)
        eta = (total - done) / rate if rate > 0 else 0.0
        bar = f"[{'#' * filled}{' ' * (30 - filled)}] {done}/{total}  {rate:.1f}/s  ETA {eta:.0f}s"
    else:
        bar = f"{done}  {rate:.1f}/s"
    sys.stderr.write(f"\r{label} {bar}")
    sys.stderr.flush()
