"""The hostile corpus (``tests/hostile.py``) against a real server: each upload's answer, and
the server's memory before and after.

    python -m bench.hostile_corpus
"""

from __future__ import annotations

from service.inference.manifest import DEFAULT_MODELS_DIR
from tests.hostile import MAX_UPLOAD_BYTES, run_corpus
from tests.server import running_server


def main() -> None:
    env = {
        "UPRIGHT360_MODELS_DIR": str(DEFAULT_MODELS_DIR),
        "UPRIGHT360_MAX_UPLOAD_BYTES": str(MAX_UPLOAD_BYTES),
    }
    with running_server(env) as (url, pid):
        run = run_corpus(url, pid)
    for case, status, code in run.answers:
        print(f"{case.name:<40} {status} {code or ''}")
    documented = len(run.answers) - len(run.wrong)
    print(f"{documented} of {len(run.answers)} answered as documented")
    print(f"/healthz answered after each: {run.healthy}")
    print(f"server RSS {run.rss_before:.0f} MB before, {run.rss_after:.0f} MB after")
    for line in run.wrong:
        print("NOT AS DOCUMENTED:", line)


if __name__ == "__main__":
    main()
