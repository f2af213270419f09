"""What a larger depth encoder would cost: `/pipeline` latency with the depth network built on
EfficientNet-Lite0, Lite1 and Lite2, against a real ``upright360 serve`` on loopback.

Each variant is the shipped architecture (``training.depth_model.DepthNet``, the same decoder)
with randomly initialised weights: the cost of a network does not depend on its weights (for
their accuracy, ``train-depth --encoder``). Each is exported at the shipped model's input size
into a copy of ``models/``, under the shipped manifest (its test-time views), and served by
its own server; the shipped models are served too, as a check that the random Lite0 costs
what the shipped one does. The servers answer in alternating rounds, so that a drift of the
machine hits every variant; each p50 (one client, 2048x1024 JPEG) is printed with its ratio
to the random Lite0's, and the batch-1 ONNX forward of each network (one thread, also in
alternating rounds) with its ratio too.

    python -m bench.bench_depth_encoder --image ROOM [--requests 10] [--rounds 3]

Needs the train extra (torch).
"""

from __future__ import annotations

import argparse
import contextlib
import shutil
import statistics
import tempfile
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from bench.bench_service import latencies, panorama_jpeg, photo_jpeg
from bench.timing import median_ms
from service.inference.manifest import load_manifest
from tests.server import ROOT, running_server
from training.depth_model import DepthNet
from training.export import export_onnx

VARIANTS = ("lite0", "lite1", "lite2")


def models_with_depth(out: Path, variant: str) -> Path:
    """A copy of ``models/`` whose depth network is ``DepthNet`` on ``variant`` with random
    weights, exported at the shipped manifest's input size (the manifest kept)."""
    shutil.copytree(ROOT / "models", out)
    shipped = load_manifest(out / "depth.json")
    torch.manual_seed(0)
    model = DepthNet(encoder=variant, pretrained=False).eval()
    export_onnx(model, shipped.path, (shipped.input.height, shipped.input.width), "depth")
    return out


def depth_session(models: Path) -> tuple[ort.InferenceSession, dict[str, np.ndarray]]:
    """``models``' depth network on one ONNX Runtime thread, and a batch-1 input for it."""
    manifest = load_manifest(models / "depth.json")
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(manifest.path), options, providers=["CPUExecutionProvider"])
    x = np.zeros((1, 3, manifest.input.height, manifest.input.width), np.float32)
    return session, {manifest.input.name: x}


def forward_ms(dirs: dict[str, Path], rounds: int, repeats: int = 5) -> dict[str, float]:
    """Median batch-1 forward of each depth network in ms, the networks in alternating
    rounds."""
    sessions = {name: depth_session(path) for name, path in dirs.items()}
    times: dict[str, list[float]] = {name: [] for name in dirs}
    for _ in range(rounds):
        for name, (session, feed) in sessions.items():
            times[name].append(median_ms(lambda s=session, f=feed: s.run(None, f), repeats))
    return {name: statistics.median(t) for name, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", default=None, help="an upright room panorama (real photo)")
    parser.add_argument("--requests", type=int, default=10, help="latency samples per round")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds")
    args = parser.parse_args()
    body = photo_jpeg(args.image) if args.image else panorama_jpeg(1024)
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        dirs = {"shipped": ROOT / "models"}
        dirs |= {v: models_with_depth(Path(tmp) / v, v) for v in VARIANTS}
        forwards = forward_ms(dirs, args.rounds)
        urls = {
            name: stack.enter_context(running_server({"UPRIGHT360_MODELS_DIR": str(path)}))[0]
            for name, path in dirs.items()
        }
        times: dict[str, list[float]] = {name: [] for name in dirs}
        for _ in range(args.rounds):
            for name, url in urls.items():
                times[name] += latencies(url, "/pipeline", body, args.requests)
    base_p50, base_forward = statistics.median(times["lite0"]), forwards["lite0"]
    for name in dirs:
        p50 = statistics.median(times[name])
        print(
            f"{name:8s} /pipeline p50 {p50:7.1f} ms ({p50 / base_p50:.2f}x lite0), "
            f"depth forward {forwards[name]:6.1f} ms ({forwards[name] / base_forward:.2f}x)"
        )


if __name__ == "__main__":
    main()
