"""Run ``upright360 serve`` in a child process on a free local port (tests and benchmarks)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_until_ready(url: str, timeout_s: float, alive: Callable[[], None]) -> None:
    """Return once ``url``'s /readyz answers 200; ``alive()`` raises when the server has died;
    ``RuntimeError`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        alive()
        try:
            if httpx.get(f"{url}/readyz", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError("server did not become ready")
        time.sleep(0.2)


@contextmanager
def running_server(
    env: dict[str, str] | None = None,
    timeout_s: float = 60.0,
    workers: int = 1,
    checkout: Path | None = None,
) -> Iterator[tuple[str, int]]:
    """Start ``upright360 serve`` on a free port; yield (base URL, pid) once /readyz answers.

    ``env`` adds to the environment (``UPRIGHT360_*`` settings). The server's output goes to
    a temporary file (a pipe nobody reads would fill and stall it), shown if it fails to start.
    ``checkout``: another checkout of the project to serve (an earlier commit, for a baseline
    measured in the same run), whose CLI module may be the older ``service.cli``.
    """
    port = free_port()
    environment = {**os.environ, **(env or {})}
    root = checkout or ROOT
    module = (
        "service.cli.main" if (root / "service" / "cli" / "main.py").is_file() else "service.cli"
    )
    if checkout is not None:
        environment["PYTHONPATH"] = str(checkout)
    command = [sys.executable, "-m", module, "serve", "--port", str(port)]
    with tempfile.TemporaryFile() as log:
        process = subprocess.Popen(
            [*command, "--workers", str(workers)],
            env=environment,
            cwd=root,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        url = f"http://127.0.0.1:{port}"

        def alive() -> None:
            if process.poll() is not None:
                log.seek(0)
                output = log.read().decode(errors="replace")
                raise RuntimeError(f"server exited with {process.returncode}:\n{output}")

        try:
            wait_until_ready(url, timeout_s, alive)
            yield url, process.pid
        finally:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
