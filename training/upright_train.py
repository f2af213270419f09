"""``upright360 train-upright``: train VectorUp or AnglesUp, with checkpoints and resume.

One command line reproduces a shipped model. Everything the run needs (the pose caches, the
checkpoints, the log) lives in ``--workdir``; running the same command again resumes from the
last checkpoint. The same command with a larger ``--max-samples``, ``--real-poses`` and
``--device cuda`` is the full-size run.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from service import datasets, preprocess, rotation
from service.upright import vector_to_polar_azimuth
from training import augment, upright_data
from training.checkpoint import Checkpoints
from training.export import export_upright
from training.upright_model import UprightNet, angles_loss, vector_loss


def _plain(args: argparse.Namespace) -> dict:
    """The command line as saved in checkpoints (without the handler)."""
    return {k: v for k, v in vars(args).items() if k != "func"}


def _tensor(images: np.ndarray, device: str) -> torch.Tensor:
    return torch.from_numpy(preprocess.normalise(images)).to(device)


def _loss(model: UprightNet, x: torch.Tensor, vectors: np.ndarray) -> torch.Tensor:
    if model.kind == "vector":
        target = torch.as_tensor(vectors, dtype=torch.float32, device=x.device)
        return vector_loss(model(x), target)
    scaled = vector_to_polar_azimuth(vectors) / np.array([180.0, 360.0])
    target = torch.as_tensor(scaled, dtype=torch.float32, device=x.device)
    return angles_loss(model.raw(x), target)


def predict_vectors(model: UprightNet, images: np.ndarray, device: str) -> np.ndarray:
    """Unit vectors (N, 3) from the torch model, in batches of 32, no augmentation."""
    from service.upright import polar_azimuth_to_vector

    model.eval()
    out = []
    with torch.no_grad():
        for start in range(0, len(images), 32):
            y = model(_tensor(np.asarray(images[start : start + 32]), device)).cpu().numpy()
            out.append(polar_azimuth_to_vector(y) if model.kind == "angles" else y)
    vectors = np.concatenate(out).astype(np.float64)
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True).clip(1e-12)


def validate(model: UprightNet, cache: upright_data.PoseCache, device: str) -> dict[str, float]:
    """Angular error statistics of the model on a validation cache."""
    errors = np.asarray(
        rotation.angular_error_deg(predict_vectors(model, cache.images, device), cache.vectors)
    )
    return {
        "mean_deg": float(errors.mean()),
        "median_deg": float(np.median(errors)),
        "under_5": float(np.mean(errors < 5)),
        "under_12": float(np.mean(errors < 12)),
    }


def build_caches(args: argparse.Namespace, workdir: Path):
    """The training and validation pose caches (built once, then reused)."""
    train_real, val_real = datasets.split_real(datasets.real_panoramas(args.data))
    if not train_real or not val_real:
        raise ValueError(f"{args.data}: need panoramas in both the train and validation split")
    hw = args.input_size
    tag = f"{hw[1]}x{hw[0]}"
    train_sources = upright_data.real_sources(train_real)
    train_caches = [
        upright_data.build_pose_cache(
            workdir / f"cache-real-{tag}-{args.real_poses}",
            train_sources,
            args.real_poses,
            hw,
            args.seed,
            "real poses",
        )
    ]
    if args.synthetic:
        synthetic = upright_data.synthetic_sources(
            args.synthetic, 1_000_000 + args.seed, args.synthetic_height
        )
        train_caches.append(
            upright_data.build_pose_cache(
                workdir / f"cache-synthetic-{tag}-{args.synthetic}x{args.synthetic_poses}",
                synthetic,
                args.synthetic_poses,
                hw,
                args.seed + 1,
                "synthetic poses",
            )
        )
    val_cache = upright_data.build_pose_cache(
        workdir / f"cache-val-{tag}-{args.val_poses}",
        upright_data.real_sources(val_real),
        args.val_poses,
        hw,
        args.seed + 2,
        "validation poses",
    )
    return train_caches, val_cache


def mixed_batches(caches, batch_size: int, rng: np.random.Generator):
    """Batches drawn from several caches in proportion to their sizes."""
    sizes = np.array([len(c) for c in caches], dtype=float)
    streams = [upright_data.batches(c, batch_size, rng) for c in caches]
    while True:
        yield next(streams[int(rng.choice(len(caches), p=sizes / sizes.sum()))])


def run(args: argparse.Namespace) -> int:
    """Train (or resume), validating every ``--epoch-samples`` samples; export at the end."""
    workdir = Path(args.workdir or Path.home() / ".cache/upright360" / f"upright-{args.kind}")
    workdir.mkdir(parents=True, exist_ok=True)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    train_caches, val_cache = build_caches(args, workdir)

    head = args.head if args.kind == "vector" else None
    model = UprightNet(
        args.kind, frozen_blocks=args.frozen_blocks, head=head, input_hw=args.input_size
    ).to(args.device)
    optimizer = torch.optim.SGD(
        model.parameter_groups(args.lr_new, args.lr_pretrained), momentum=0.9, nesterov=True
    )
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer, factor=0.1, patience=10)
    rng = np.random.default_rng(args.seed)
    checkpoints = Checkpoints(workdir)
    state = checkpoints.resume(model, optimizer, scheduler, rng, args.device)
    if state is None:
        state = {"samples": 0, "best": math.inf, "history": []}
    else:
        print(f"resumed from {checkpoints.last} at {state['samples']} samples", flush=True)

    stream = mixed_batches(train_caches, args.batch_size, rng)
    started = time.monotonic()
    log = (workdir / "log.jsonl").open("a")
    while state["samples"] < args.max_samples:
        model.train()
        losses = []
        epoch_start = time.monotonic()
        for _ in range(max(1, args.epoch_samples // args.batch_size)):
            images, vectors = augment.augment_batch(*next(stream), rng)
            loss = _loss(model, _tensor(images, args.device), vectors)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
            state["samples"] += len(images)
        metrics = validate(model, val_cache, args.device)
        scheduler.step(metrics["mean_deg"])
        record = {
            "samples": state["samples"],
            "loss": float(np.mean(losses)),
            "lr": [g["lr"] for g in optimizer.param_groups],
            "samples_per_s": len(losses) * args.batch_size / (time.monotonic() - epoch_start),
            **metrics,
        }
        state["history"].append(record)
        log.write(json.dumps(record) + "\n")
        log.flush()
        print(json.dumps(record), flush=True)
        improved = metrics["mean_deg"] < state["best"]
        state["best"] = min(state["best"], metrics["mean_deg"])
        checkpoints.save(model, optimizer, scheduler, rng, state, _plain(args), improved)
        if args.max_minutes and (time.monotonic() - started) / 60 > args.max_minutes:
            print("stopping: --max-minutes reached", flush=True)
            break
    if args.export:
        checkpoints.load_best(model)
        export_upright(model.cpu(), Path(args.export), args.input_size, state)
        print(f"exported {args.export}", flush=True)
    return 0
