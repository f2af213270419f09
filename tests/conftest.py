"""Shared fixtures: a real uvicorn server on a free port, with the shipped models."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests import server

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"


@contextmanager
def running_server(env: dict[str, str] | None = None, timeout_s: float = 60.0) -> Iterator[str]:
    """A real server with the shipped models (``env`` may override any setting)."""
    with server.running_server(
        {"UPRIGHT360_MODELS_DIR": str(MODELS), **(env or {})}, timeout_s
    ) as (url, _):
        yield url


@pytest.fixture(scope="session")
def server_url() -> Iterator[str]:
    """One server for the whole session, with a small upload limit to test 413 cheaply."""
    with running_server({"UPRIGHT360_MAX_UPLOAD_BYTES": "8000000"}) as url:
        yield url
