"""The hostile corpus (``tests/hostile.py``) against a real server: every upload gets its
documented status and code, the server answers /healthz after each, and its memory stays."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from service.io import codecs
from tests.conftest import MODELS
from tests.hostile import MAX_UPLOAD_BYTES, cases, panorama
from tests.server import running_server

ENDPOINTS = ("/upright", "/depth", "/pipeline")


def rss_mb(pid: int) -> float:
    """Resident memory of a process, MB (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


@pytest.mark.slow
def test_every_hostile_upload_gets_its_documented_answer():
    corpus = cases()
    assert len(corpus) >= 40
    env = {
        "UPRIGHT360_MODELS_DIR": str(MODELS),
        "UPRIGHT360_MAX_UPLOAD_BYTES": str(MAX_UPLOAD_BYTES),
    }
    with running_server(env) as (url, pid), httpx.Client(base_url=url, timeout=60) as http:
        warm = {"image": ("p.jpg", codecs.encode_image(panorama(), ".jpg"))}
        for endpoint in ENDPOINTS:
            assert http.post(endpoint, files=warm).status_code == 200
        before = rss_mb(pid)
        wrong = []
        for k, case in enumerate(corpus):
            response = http.post(ENDPOINTS[k % 3], **case.request())
            code = None if response.status_code == 200 else response.json()["error"]["code"]
            if (response.status_code, code) != (case.status, case.code):
                wrong.append((case.name, response.status_code, response.text[:120]))
            assert http.get("/healthz").status_code == 200, case.name
        after = rss_mb(pid)
    assert not wrong, wrong
    assert after - before < 100, (before, after)
