"""Shared fixtures: a real uvicorn server on a free port, and the app in process, both with
the shipped models."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.settings import Settings
from tests import server

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"


@contextmanager
def running_server(
    env: dict[str, str] | None = None, timeout_s: float = 60.0, workers: int = 1
) -> Iterator[str]:
    """A real server with the shipped models (``env`` may override any setting)."""
    with server.running_server(
        {"UPRIGHT360_MODELS_DIR": str(MODELS), **(env or {})}, timeout_s, workers
    ) as (url, _):
        yield url


@pytest.fixture(scope="session")
def server_url() -> Iterator[str]:
    """One server for the whole session, with a small upload limit to test 413 cheaply."""
    with running_server({"UPRIGHT360_MAX_UPLOAD_BYTES": "8000000"}) as url:
        yield url


@pytest.fixture(scope="session")
def app_client() -> Iterator[TestClient]:
    """The app in this process (FastAPI's ``TestClient``, real ONNX sessions), for fast tests
    of the HTTP layer; its upload limit is 2 MB."""
    settings = Settings(models_dir=MODELS, max_upload_bytes=2_000_000, inference_workers=2)
    with TestClient(create_app(settings)) as client:
        yield client
