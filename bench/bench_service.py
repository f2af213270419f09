"""Service latency, throughput and memory, against a real ``upright360 serve`` on loopback.

- /upright on a 2048x1024 JPEG: p50 / p90 latency with one client (TTA on, the default), for a
  tilted room (the lines refine the CNN's single view) and for a scene without lines (ground
  and sky: the CNN's horizon views answer too);
- /pipeline on a 2048x1024 JPEG: p50 with one client; the multipart answer with and without
  the glTF scene (``glb=true``), in turn, and the scene's size (the answers' difference);
  throughput with 1 and 4 clients (12 requests from one client, then 6 from each of 4,
  repeated ``--rounds`` times; medians),
  with the CPU time per request of the server and of this client process;
- memory: 16 concurrent 8192x4096 JPEG uploads to /upright; peak RSS of the server (VmHWM);
- the depth EXR of that 2048x1024 input (exact, from /depth?format=npy): size and ZIP writing
  time with every mantissa bit and with the service's ``exr_mantissa_bits``, at OpenEXR's
  default zlib level and at the service's ``exr_zip_level``, on the service's ``exr_threads``
  (``bench_exr`` for the writing itself);
- with ``--baseline-checkout``, each p50 against that checkout's server in the same run, and
  whether both give the same depth (/depth and /pipeline, the largest difference).

    python -m bench.bench_service [--requests 20] [--rounds 5] [--image ROOM --outdoor-image HILL]

The floors (``floor_parts``, measured in this process before the server starts, one thread):
/upright's is the JPEG decode plus one batch-1 forward of the served upright model;
/pipeline's adds one depth forward and two remaps of the input's size. Each p50 is printed as
a ratio to its floor, /pipeline's also to the floor with every forward of the depth model's
test-time views (4 views run as two halves on two cores: two forwards' time).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import dataclasses
import io
import os
import statistics
import time
from pathlib import Path

import cv2
import httpx
import numpy as np

from bench.timing import median_ms
from service.api.responses import with_metadata
from service.api.settings import Settings
from service.evaluation import poses
from service.geometry import resample, sphere
from service.inference import preprocess
from service.inference.depth import DepthEstimator
from service.inference.sessions import MIN_SPLIT_BATCH
from service.inference.upright import UprightEstimator
from service.io import codecs, metadata, partial
from service.io.decode import decode_panorama
from service.synthetic import describe, generate, render
from tests.server import ROOT, running_server

BARE_SEED = 0  # its ground has no tile grid (seed 3's is refined as a room frame)


def panorama_jpeg(height: int, seed: int = 3, lines: bool = True) -> bytes:
    """A tilted synthetic room as JPEG (rendered at 1024x512 and resized for big sizes), or
    without ``lines`` an outdoor scene with every object removed (ground and sky)."""
    from service.io.pixels import resize_image

    if lines:
        scene = generate(seed, height=min(height, 512), kind="indoor").rgb
    else:
        bare = dataclasses.replace(describe(seed, "outdoor"), prisms=[], spheres=[])
        scene = render(bare, min(height, 512)).rgb
    tilted = resample.rotate(scene, sphere.align_rotation(sphere.pitch_roll_to_vector(20, 30)).T)
    return codecs.encode_image(resize_image(tilted, (height, 2 * height)), ".jpg", 90)


def photo_jpeg(path: str, pitch_roll: tuple[float, float] = (20.0, 30.0)) -> bytes:
    """A real upright panorama tilted by ``pitch_roll`` at full size, 2048x1024 JPEG."""
    upright = poses.load_rgb_panorama(path)
    v = sphere.pitch_roll_to_vector(*pitch_roll)
    return codecs.encode_image(poses.tilt(upright, v, (1024, 2048)), ".jpg", 90)


def floor_parts(body: bytes, repeats: int = 15) -> dict[str, float]:
    """What a request must cost at least, single-threaded, medians in ms: the JPEG decode,
    one batch-1 forward of the served upright model, one of the depth model and those of its
    test-time views (``depth_rounds``), one remap of the decoded image (2048x1024) on a
    precomputed map."""
    cv2.setNumThreads(1)
    settings = Settings()
    image = codecs.decode_image(body)
    upright = UprightEstimator.from_models_dir(settings.models_dir, settings.upright_model, 1)
    depth = DepthEstimator.from_models_dir(settings.models_dir, settings.depth_model, 1)
    small = upright.model_input(image)
    spec = depth.manifest.input
    depth_input = preprocess.normalise(depth.model_input(image), spec.mean, spec.std)
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(20.0, 30.0))
    maps = resample.sampling_map(rotation, image.shape[:2], image.shape[:2])
    forward = median_ms(lambda: depth.session.run(None, {spec.name: depth_input}), repeats)
    return {
        "decode": median_ms(lambda: codecs.decode_image(body), repeats),
        "upright forward": median_ms(lambda: upright.predict(small[None]), repeats),
        "depth forward": forward,
        "depth forwards of its views": depth_rounds(depth.views) * forward,
        "remap": median_ms(lambda: cv2.remap(image, *maps, cv2.INTER_LINEAR), repeats),
    }


def metadata_ms(body: bytes, repeats: int = 30) -> tuple[float, float]:
    """What the Photo Sphere metadata adds to a request on ``body`` (a JPEG without XMP),
    medians in ms: reading its metadata blocks and cropped area at decoding, and writing the
    metadata into the aligned JPEG once encoded (``responses.with_metadata``)."""
    decoded = decode_panorama(body, Settings().decode_limits())
    up = sphere.UP

    def read() -> None:
        found = metadata.read_metadata(body, "jpeg")
        partial.cropped_area(found.photo_sphere, (decoded.width, decoded.height))

    encoded = codecs.encode_image(decoded.image, ".jpg")
    shape = decoded.image.shape

    def write() -> None:
        with_metadata(decoded.metadata, encoded, shape, up, "jpeg", False)

    return median_ms(read, repeats), median_ms(write, repeats)


def depth_rounds(views: int) -> int:
    """Forwards one after the other for the depth model's views: ``run_single_output`` splits
    a batch of at least ``MIN_SPLIT_BATCH`` into two halves at once."""
    return views if views < MIN_SPLIT_BATCH else -(-views // 2)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM")


def latencies(url: str, path: str, body: bytes, count: int) -> list[float]:
    out = []
    with httpx.Client(base_url=url, timeout=120) as http:
        http.post(path, files={"image": ("p.jpg", body)}).raise_for_status()  # warm-up
        for _ in range(count):
            start = time.perf_counter()
            http.post(path, files={"image": ("p.jpg", body)}).raise_for_status()
            out.append((time.perf_counter() - start) * 1000)
    return out


def paired_latencies(
    targets: tuple[str, str], body: bytes, count: int
) -> tuple[list[float], list[float], list[int]]:
    """Latencies of two URLs (two paths, or one path on two servers) taken in turn, so that
    a drift of the machine hits both, and the sizes of their answers, bytes."""
    out: tuple[list[float], list[float]] = ([], [])
    with httpx.Client(timeout=120) as http:
        size = [len(http.post(t, files={"image": ("p.jpg", body)}).content) for t in targets]
        for _ in range(count):
            for times, target in zip(out, targets, strict=True):
                start = time.perf_counter()
                http.post(target, files={"image": ("p.jpg", body)}).raise_for_status()
                times.append((time.perf_counter() - start) * 1000)
    return out[0], out[1], size


async def throughput(url: str, path: str, body: bytes, clients: int, per_client: int) -> float:
    """Requests per second with ``clients`` concurrent clients, each sending in a loop."""

    async def one(http: httpx.AsyncClient) -> None:
        for _ in range(per_client):
            (await http.post(path, files={"image": ("p.jpg", body)})).raise_for_status()

    async with httpx.AsyncClient(base_url=url, timeout=300) as http:
        start = time.perf_counter()
        await asyncio.gather(*[one(http) for _ in range(clients)])
        return clients * per_client / (time.perf_counter() - start)


def measured_round(url: str, body: bytes, clients: int, server_pid: int) -> tuple[float, ...]:
    """(requests/s, server CPU ms per request, this client's CPU ms per request) of 24
    /pipeline requests from ``clients`` concurrent clients."""
    per_client = 24 // clients
    server, client = cpu_seconds(server_pid), cpu_seconds(os.getpid())
    rate = asyncio.run(throughput(url, "/pipeline", body, clients, per_client))
    requests = per_client * clients
    return (
        rate,
        (cpu_seconds(server_pid) - server) * 1000 / requests,
        (cpu_seconds(os.getpid()) - client) * 1000 / requests,
    )


async def burst(url: str, body: bytes, count: int) -> list[int]:
    async with httpx.AsyncClient(base_url=url, timeout=600) as http:
        calls = [http.post("/upright", files={"image": ("big.jpg", body)}) for _ in range(count)]
        return [r.status_code for r in await asyncio.gather(*calls)]


def same_depth(url: str, old_url: str, body: bytes) -> str:
    """Whether two servers give the same depth of ``body``: /depth (npy, exact) and the
    /pipeline depth EXR, the largest difference of each."""
    answers = []
    with httpx.Client(timeout=120) as http:
        for base in (url, old_url):
            files = {"image": ("p.jpg", body)}
            exact = np.load(io.BytesIO(http.post(f"{base}/depth?format=npy", files=files).content))
            answer = http.post(f"{base}/pipeline", files=files).raise_for_status().json()
            exr = codecs.decode_depth_exr(base64.b64decode(answer["depth"]["data"]))
            answers.append((exact, exr))
    (new_depth, new_exr), (old_depth, old_exr) = answers
    return (
        f"the same depth as the baseline: /depth largest difference "
        f"{np.abs(new_depth - old_depth).max():.3g}, /pipeline "
        f"{np.abs(new_exr - old_exr).max():.3g} (relative units)"
    )


def exr_costs(
    depth: np.ndarray, bits: int, zip_level: int, repeats: int = 10
) -> tuple[float, float]:
    """(MB, median ms) of ``codecs.encode_depth_exr(depth, bits)`` at ``zip_level``."""
    codecs.set_exr_zip_level(zip_level)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        data = codecs.encode_depth_exr(depth, bits)
        times.append((time.perf_counter() - start) * 1000)
    return len(data) / 1e6, statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=20, help="latency samples per path")
    parser.add_argument("--rounds", type=int, default=5, help="throughput rounds (1, 4 clients)")
    parser.add_argument("--image", default=None, help="an upright room panorama (real photo)")
    parser.add_argument("--outdoor-image", default=None, help="an upright line-free outdoor one")
    parser.add_argument(
        "--baseline-checkout",
        type=Path,
        default=None,
        help="another checkout (e.g. an earlier commit) whose server answers the same requests "
        "in this run, with its own models, in turn with this one: the p50 ratios and "
        "differences new - baseline",
    )
    args = parser.parse_args()
    body = photo_jpeg(args.image) if args.image else panorama_jpeg(1024)
    bare = (
        photo_jpeg(args.outdoor_image)
        if args.outdoor_image
        else panorama_jpeg(1024, BARE_SEED, lines=False)
    )
    parts = floor_parts(body)
    print("floors, one thread: " + ", ".join(f"{k} {v:.1f} ms" for k, v in parts.items()))
    read_ms, write_ms = metadata_ms(body)
    print(
        f"Photo Sphere metadata of this JPEG (no XMP): read {read_ms:.3f} ms, written on the "
        f"aligned JPEG {write_ms:.3f} ms, {read_ms + write_ms:.2f} ms per request"
    )
    upright_floor = parts["decode"] + parts["upright forward"]
    pipeline_floor = upright_floor + parts["depth forward"] + 2 * parts["remap"]
    views_floor = pipeline_floor - parts["depth forward"] + parts["depth forwards of its views"]
    env = {"UPRIGHT360_MODELS_DIR": str(ROOT / "models")}
    with running_server(env) as (url, pid):
        up = latencies(url, "/upright", body, args.requests)
        up_bare = latencies(url, "/upright", bare, args.requests)
        pipe = latencies(url, "/pipeline", body, args.requests)
        for label, times in (("", up), (" without lines", up_bare)):
            p50 = statistics.median(times)
            print(
                f"/upright 2048x1024 JPEG{label}, 1 client:  p50 {p50:7.1f} ms  "
                f"p90 {np.percentile(times, 90):7.1f} ms  ({p50 / upright_floor:.2f}x its floor)"
            )
        p50 = statistics.median(pipe)
        print(
            f"/pipeline 2048x1024 JPEG, 1 client: p50 {p50:7.1f} ms  "
            f"p90 {np.percentile(pipe, 90):7.1f} ms  ({p50 / pipeline_floor:.2f}x its floor, "
            f"{p50 / views_floor:.2f}x with the views' depth forwards)"
        )
        plain, with_glb, size = paired_latencies(
            (f"{url}/pipeline?output=multipart", f"{url}/pipeline?output=multipart&glb=true"),
            body,
            args.requests,
        )
        ratio = statistics.median(with_glb) / statistics.median(plain)
        print(
            f"/pipeline multipart 2048x1024 JPEG, in turn: p50 {statistics.median(plain):7.1f} ms, "
            f"with the glTF scene {statistics.median(with_glb):7.1f} ms ({ratio:.2f}x; "
            f"the scene's part {(size[1] - size[0]) / 1e6:.2f} MB)"
        )
        if args.baseline_checkout:
            baseline_env = {"UPRIGHT360_MODELS_DIR": str(args.baseline_checkout / "models")}
            with running_server(baseline_env, checkout=args.baseline_checkout) as (old_url, _):
                for label, path, data in (
                    ("/upright", "/upright", body),
                    ("/upright without lines", "/upright", bare),
                    ("/pipeline", "/pipeline", body),
                ):
                    new, old, _ = paired_latencies(
                        (f"{url}{path}", f"{old_url}{path}"), data, args.requests
                    )
                    new_p50, old_p50 = statistics.median(new), statistics.median(old)
                    print(
                        f"baseline {label}, in turn: p50 {old_p50:7.1f} ms; this checkout "
                        f"{new_p50 / old_p50:.2f}x it ({new_p50 - old_p50:+.1f} ms)"
                    )
                print(same_depth(url, old_url, body))
        rounds: dict[int, list[tuple[float, ...]]] = {1: [], 4: []}
        for _ in range(args.rounds):  # alternating, so that a drift of the machine hits both
            for clients, measured in rounds.items():
                measured.append(measured_round(url, body, clients, pid))
        (one, cpu_one, client_one), (four, cpu_four, client_four) = (
            [statistics.median(column) for column in zip(*rounds[c], strict=True)] for c in (1, 4)
        )
        print(
            f"/pipeline throughput, median of {args.rounds} rounds: 1 client {one:.2f} req/s, "
            f"4 clients {four:.2f} req/s ({four / one:.2f}x); rounds "
            + ", ".join(f"{a[0]:.2f}/{b[0]:.2f}" for a, b in zip(rounds[1], rounds[4], strict=True))
        )
        print(
            f"/pipeline server CPU per request: 1 client {cpu_one:.0f} ms "
            f"({cpu_one * one / 1000:.2f} cores busy), "
            f"4 clients {cpu_four:.0f} ms ({cpu_four * four / 1000:.2f} cores busy)"
        )
        print(
            f"/pipeline client (this process) CPU per request: 1 client {client_one:.0f} ms, "
            f"4 clients {client_four:.0f} ms ({client_four * four / 1000:.2f} cores busy)"
        )
        with httpx.Client(base_url=url, timeout=120) as http:
            answer = http.post("/depth?format=npy", files={"image": ("p.jpg", body)})
        depth = np.load(io.BytesIO(answer.raise_for_status().content))
    settings = Settings()
    codecs.set_exr_threads(settings.exr_threads)
    for bits in sorted({codecs.FLOAT32_MANTISSA_BITS, settings.exr_mantissa_bits}):
        for level in sorted({codecs.EXR_DEFAULT_ZIP_LEVEL, settings.exr_zip_level}):
            size_mb, ms = exr_costs(depth, bits, level)
            print(
                f"depth EXR 2048x1024, {bits} mantissa bits, zip level {level}, "
                f"{settings.exr_threads} OpenEXR threads: "
                f"{size_mb:.2f} MB in {ms:.1f} ms"
            )
    with running_server(env) as (url, pid):
        big = panorama_jpeg(4096)
        statuses = asyncio.run(burst(url, big, 16))
        counts = {s: statuses.count(s) for s in sorted(set(statuses))}
        print(
            f"16 concurrent 8192x4096 JPEG uploads ({len(big) / 1e6:.1f} MB each): "
            f"statuses {counts}, server peak RSS {peak_rss_mb(pid):.0f} MB"
        )


if __name__ == "__main__":
    main()
