"""Files written whole: a temporary name beside the target, then a rename, so that a process
killed while writing leaves the previous file (or none), never half of one."""

from __future__ import annotations

import os
from pathlib import Path


def write_whole(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through ``<path>.partial`` and an atomic rename."""
    partial = path.with_name(path.name + ".partial")
    partial.write_bytes(data)
    os.replace(partial, path)
