"""The hostile video corpus (``tests/hostile_video.py``) against a real server: each upload's
answer at ``POST /video`` and, where admitted, how its job ended; the server's health after
each and its memory before and after.

    python -m bench.hostile_video
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from service.inference.manifest import DEFAULT_MODELS_DIR
from tests import hostile_video
from tests.hostile import rss_mb
from tests.server import running_server


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="upright360-hostile-video-") as folder:
        cases = hostile_video.build(Path(folder) / "corpus")
        env = {
            "UPRIGHT360_MODELS_DIR": str(DEFAULT_MODELS_DIR),
            "UPRIGHT360_JOB_DIR": str(Path(folder) / "jobs"),
            **hostile_video.SETTINGS,
        }
        with running_server(env) as (url, pid):
            before = rss_mb(pid)
            answers = hostile_video.run_corpus(url, cases)
            after = rss_mb(pid)
    for a in answers:
        job = "" if a.job_state is None else f" -> job {a.job_state} {a.job_code or ''}"
        print(f"{a.case.name:<32} {a.status} {a.code or ''}{job}")
    documented = sum(a.as_documented for a in answers)
    print(f"{documented} of {len(answers)} answered as documented")
    print(f"5xx answers: {sum(a.status >= 500 for a in answers)}")
    print(f"/healthz answered after each: {all(a.healthy for a in answers)}")
    print(f"server RSS {before:.0f} MB before, {after:.0f} MB after")
    for a in answers:
        if not a.as_documented:
            print("NOT AS DOCUMENTED:", a)


if __name__ == "__main__":
    main()
