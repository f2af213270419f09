"""The hostile corpus (``tests/hostile.py``) against a real server: every upload gets its
documented status and code, the server answers /healthz after each, and its memory stays."""

from __future__ import annotations

import pytest

from tests.conftest import MODELS
from tests.hostile import MAX_UPLOAD_BYTES, cases, run_corpus
from tests.server import running_server


@pytest.mark.slow
def test_every_hostile_upload_gets_its_documented_answer():
    assert len(cases()) >= 40
    env = {
        "UPRIGHT360_MODELS_DIR": str(MODELS),
        "UPRIGHT360_MAX_UPLOAD_BYTES": str(MAX_UPLOAD_BYTES),
    }
    with running_server(env) as (url, pid):
        run = run_corpus(url, pid)
    assert not run.wrong, run.wrong
    assert run.healthy
    assert run.rss_after - run.rss_before < 100, (run.rss_before, run.rss_after)
