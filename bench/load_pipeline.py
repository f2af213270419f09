"""Load: many concurrent clients against ``/pipeline`` of a real ``upright360 serve`` on loopback.

``--clients`` clients (default 64) post the same tilted 2048x1024 JPEG for ``--seconds``
(default 60), each waiting for its answer before the next request. Prints the statuses
(everything but 200 must be 503 with ``Retry-After``), p50/p99 latency of the answered
requests, throughput, the server's peak resident memory (sampled every 0.5 s), and its open
file descriptors and temporary files before and after (the server's TMPDIR is a fresh folder).

    python -m bench.load_pipeline \
        --image ../shared/data/panoramas/zillow__zind__floor_01_partial_room_01_pano_14.jpg
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import os
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from service.evaluation import poses
from service.geometry import sphere
from service.io import codecs
from service.synthetic import generate
from tests.server import running_server


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def open_files(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def tilted_jpeg(image_path: str | None) -> bytes:
    """A 2048x1024 JPEG of a real panorama (or a synthetic room) tilted by pitch 20, roll -15."""
    upright = (
        poses.load_rgb_panorama(image_path)
        if image_path
        else generate(7, height=1024, kind="indoor").rgb
    )
    v = sphere.pitch_roll_to_vector(20.0, -15.0)
    return codecs.encode_image(poses.tilt(upright, v, (1024, 2048)), ".jpg", 90)


async def load(url: str, body: bytes, clients: int, seconds: float, pid: int) -> dict:
    statuses: collections.Counter = collections.Counter()
    retry_after_missing, latencies, peak = 0, [], rss_mb(pid)
    stop = time.monotonic() + seconds

    async def client() -> None:
        nonlocal retry_after_missing
        async with httpx.AsyncClient(base_url=url, timeout=300) as http:
            while time.monotonic() < stop:
                start = time.perf_counter()
                try:
                    response = await http.post("/pipeline", files={"image": ("p.jpg", body)})
                except httpx.HTTPError as exc:
                    statuses[type(exc).__name__] += 1
                    continue
                statuses[response.status_code] += 1
                if response.status_code == 200:
                    latencies.append(time.perf_counter() - start)
                elif response.status_code == 503:
                    retry_after_missing += "Retry-After" not in response.headers
                    await asyncio.sleep(float(response.headers.get("Retry-After", 1)))

    async def sample() -> None:
        nonlocal peak
        while time.monotonic() < stop:
            peak = max(peak, rss_mb(pid))
            await asyncio.sleep(0.5)

    began = time.monotonic()
    await asyncio.gather(sample(), *[client() for _ in range(clients)])
    elapsed = time.monotonic() - began
    return {
        "statuses": dict(statuses),
        "retry_after_missing": retry_after_missing,
        "latencies": np.array(latencies),
        "elapsed": elapsed,
        "peak_rss_mb": peak,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", default=None, help="an upright panorama (default: synthetic)")
    parser.add_argument("--clients", type=int, default=64)
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    body = tilted_jpeg(args.image)
    with (
        tempfile.TemporaryDirectory() as tmp,
        running_server({"TMPDIR": tmp}, timeout_s=120) as (url, pid),
    ):
        httpx.post(f"{url}/pipeline", files={"image": ("p.jpg", body)}, timeout=120)
        fds_before, tmp_before = open_files(pid), len(os.listdir(tmp))
        result = asyncio.run(load(url, body, args.clients, args.seconds, pid))
        time.sleep(2.0)  # connections close
        fds_after, tmp_after = open_files(pid), len(os.listdir(tmp))
    latencies = result["latencies"]
    answered = len(latencies)
    print(f"{args.clients} clients x {args.seconds:.0f} s, /pipeline 2048x1024 JPEG, {len(body)} B")
    print(
        f"statuses {result['statuses']}; 503 without Retry-After: {result['retry_after_missing']}"
    )
    if answered:
        print(
            f"answered {answered}: p50 {1000 * np.median(latencies):.0f} ms, "
            f"p99 {1000 * np.percentile(latencies, 99):.0f} ms, "
            f"throughput {answered / result['elapsed']:.2f} req/s"
        )
    print(f"server peak RSS {result['peak_rss_mb']:.0f} MB")
    print(f"open file descriptors {fds_before} -> {fds_after}")
    print(f"temporary files {tmp_before} -> {tmp_after}")


if __name__ == "__main__":
    main()
