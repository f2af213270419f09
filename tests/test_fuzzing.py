"""Schema fuzzing: schemathesis over the committed OpenAPI, against a real server on loopback.

The server runs with an API key, so the authentication checks have something to check. One
check is left out: ``positive_data_acceptance`` expects every schema-valid request to
succeed, but the schema cannot say "an equirectangular image" (a binary field), so random
bytes are rightly refused with 415/422.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.conftest import MODELS, ROOT
from tests.server import running_server

KEY = "fuzzing-key"


@pytest.mark.slow
def test_schemathesis_finds_no_server_error_and_no_schema_violation(tmp_path):
    env = {
        "UPRIGHT360_MODELS_DIR": str(MODELS),
        "UPRIGHT360_MAX_UPLOAD_BYTES": "2000000",
        "UPRIGHT360_API_KEY": KEY,
        "UPRIGHT360_JOB_DIR": str(tmp_path / "jobs"),
    }
    report = tmp_path / "schemathesis.json"
    with running_server(env) as (url, _):
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "schemathesis.cli",
                "run",
                str(ROOT / "openapi" / "openapi.json"),
                "--url",
                url,
                "--checks",
                "all",
                "--exclude-checks",
                "positive_data_acceptance",
                "--max-examples",
                "300",
                "--seed",
                "1",
                "--workers",
                "1",
                "--header",
                f"X-API-Key: {KEY}",
                "--suppress-health-check",
                "all",
                "--report",
                "json",
                "--report-json-path",
                str(report),
            ],
            capture_output=True,
            text=True,
            timeout=900,
            cwd=tmp_path,  # schemathesis keeps its cache in the working folder
        )
    summary = json.loads(report.read_text())
    assert summary["test_cases"]["generated"] >= 1000, summary["test_cases"]
    assert summary["operations"]["tested"] == 13
    assert not summary["failures"] and not summary["errors"], run.stdout[-3000:]
    assert run.returncode == 0, run.stdout[-3000:]
