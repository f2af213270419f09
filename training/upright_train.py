"""``upright360 train-upright``: train VectorUp, AnglesUp or AxisUp, with checkpoints and resume.

One command line reproduces a shipped model. Everything the run needs (the source banks, the
selection cache, the checkpoints, the log) lives in ``--workdir``; running the same command
again resumes from the last checkpoint. Training samples are drawn on the fly from the training
split (``training.upright_data``); checkpoints and the learning-rate schedule follow the
*selection fold* of the training split (``datasets.selection_fold``), never the validation
split. The same command with a larger ``--max-samples`` and ``--device cuda`` is the full-size
run.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

from service.evaluation import datasets, poses
from service.geometry import sphere
from service.inference import preprocess
from service.inference.upright import polar_azimuth_to_vector, vector_to_polar_azimuth
from training import augment, upright_data
from training.export import export_upright
from training.loop import run_epochs
from training.upright_model import (
    UprightNet,
    angles_loss,
    axis_logits,
    cell_vector_loss,
    unit,
    vector_loss,
)

SYNTHETIC_SEED = 1_000_000  # first synthetic scene of the bank (quantize's start at 6e6)


def _tensor(images: np.ndarray, device: str) -> torch.Tensor:
    return torch.from_numpy(preprocess.normalise(images)).to(device)


def _loss(
    model: UprightNet, x: torch.Tensor, vectors: np.ndarray, cell_weight: float
) -> torch.Tensor:
    """The paper's loss on the model's output, plus ``cell_weight`` times the per-cell loss
    (spherical head only)."""
    if model.kind == "axes":
        target = torch.as_tensor(upright_data.nearest_axis(vectors), device=x.device)
        return torch.nn.functional.cross_entropy(axis_logits(model.raw(x)), target)
    if model.kind == "vector":
        target = torch.as_tensor(vectors, dtype=torch.float32, device=x.device)
        if model.head != "sphere":
            return vector_loss(model(x), target)
        cells = model.regressor.cells(model.features(x))
        loss = vector_loss(unit(cells.sum(dim=(2, 3))), target)
        return loss + cell_weight * cell_vector_loss(cells, target)
    scaled = vector_to_polar_azimuth(vectors) / np.array([180.0, 360.0])
    target = torch.as_tensor(scaled, dtype=torch.float32, device=x.device)
    return angles_loss(model.raw(x), target)


def predict(model: UprightNet, images: np.ndarray, device: str) -> np.ndarray:
    """The torch model's output for uint8 images, in batches of 32, no augmentation: unit
    vectors (N, 3), or for AxisUp the (N, 6) axis probabilities."""
    model.eval()
    out = []
    with torch.no_grad():
        for start in range(0, len(images), 32):
            y = model(_tensor(np.asarray(images[start : start + 32]), device)).cpu().numpy()
            out.append(polar_azimuth_to_vector(y) if model.kind == "angles" else y)
    values = np.concatenate(out).astype(np.float64)
    if model.kind == "axes":
        return values
    return values / np.linalg.norm(values, axis=1, keepdims=True).clip(1e-12)


def validate(model: UprightNet, cache: upright_data.PoseCache, device: str) -> dict[str, float]:
    """The model's statistics on a selection cache: angular errors (degrees), or for AxisUp
    the share of wrong axes and the mean negative log-likelihood."""
    predicted = predict(model, cache.images, device)
    if model.kind == "axes":
        labels = upright_data.nearest_axis(cache.vectors)
        chosen = predicted[np.arange(len(labels)), labels]
        return {
            "error_rate": float(np.mean(np.argmax(predicted, axis=1) != labels)),
            "nll": float(np.mean(-np.log(np.clip(chosen, 1e-12, None)))),
        }
    errors = np.asarray(sphere.angular_error_deg(predicted, cache.vectors))
    return {
        "mean_deg": float(errors.mean()),
        "median_deg": float(np.median(errors)),
        "under_5": float(np.mean(errors < 5)),
        "under_12": float(np.mean(errors < 12)),
    }


def build_data(args: argparse.Namespace, workdir: Path):
    """The source banks with their sample shares, and the selection cache (built once)."""
    train_real, _ = datasets.split_real(datasets.real_panoramas(*args.data))
    fit, select = datasets.selection_fold(train_real)
    if not fit or not select:
        raise ValueError(f"{args.data}: need panoramas in both folds of the training split")
    hw = args.input_size
    work = 2 * hw[0]  # sources are tilted at twice the model input, then area-downscaled
    banks = [
        (
            upright_data.build_bank(
                workdir / f"bank-real-{work}-{len(fit)}.npy",
                upright_data.real_sources(fit),
                work,
                "real sources",
            ),
            1.0 - (args.synthetic_share if args.synthetic else 0.0),
        )
    ]
    if args.synthetic:
        sources = upright_data.synthetic_sources(
            args.synthetic, SYNTHETIC_SEED + args.seed, args.synthetic_height
        )
        path = workdir / f"bank-synthetic-{work}-{args.synthetic}.npy"
        banks.append(
            (upright_data.build_bank(path, sources, work, "synthetic"), args.synthetic_share)
        )
    pose_law = upright_data.axis_pose if args.kind == "axes" else upright_data.uniform_pose
    if args.kind == "axes":
        pose_rng = np.random.default_rng(args.seed + 2)
        count = (len(select), args.select_poses)
        vectors = np.array([pose_law(pose_rng) for _ in range(count[0] * count[1])])
        vectors = vectors.reshape(*count, 3)
    else:
        vectors = poses.dealt_poses(args.select_poses, len(select), args.seed + 2)
    kind = "axes" if args.kind == "axes" else "lattice"
    selection = upright_data.build_pose_cache(
        workdir / f"cache-select-{kind}-{hw[1]}x{hw[0]}-{args.select_poses}",
        upright_data.real_sources(select),
        vectors,
        hw,
        args.seed + 2,
        "selection poses",
        condition_share=args.condition_share,
    )
    return banks, pose_law, selection


def run(args: argparse.Namespace) -> int:
    """Train (or resume), scoring the selection cache every ``--epoch-samples`` samples;
    export the best checkpoint at the end."""
    workdir = Path(args.workdir or Path.home() / ".cache/upright360" / f"upright-{args.kind}")
    workdir.mkdir(parents=True, exist_ok=True)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    banks, pose_law, selection = build_data(args, workdir)

    head = args.head if args.kind == "vector" else None
    model = UprightNet(
        args.kind, frozen_blocks=args.frozen_blocks, head=head, input_hw=args.input_size
    ).to(args.device)
    if args.init and not (workdir / "last.pt").is_file():  # a resumed run has its own weights
        start = torch.load(args.init, map_location=args.device, weights_only=False)
        model.load_state_dict(start["model"])
    optimizer = torch.optim.SGD(
        model.parameter_groups(args.lr_new, args.lr_pretrained), momentum=0.9, nesterov=True
    )
    rng = np.random.default_rng(args.seed)
    stream = upright_data.tilted_batches(
        banks, args.batch_size, args.input_size, pose_law, args.condition_share, rng
    )
    # the next batch is drawn on a second thread while the model trains on this one
    prefetch = ThreadPoolExecutor(max_workers=1, thread_name_prefix="batches")
    steps = 4 if args.kind == "axes" else 0  # quarter turns keep an axis pose on its axis

    def draw() -> tuple[np.ndarray, np.ndarray]:
        return augment.augment_batch(*next(stream), rng, steps)

    pending = prefetch.submit(draw)

    def step() -> tuple[torch.Tensor, int]:
        nonlocal pending
        images, vectors = pending.result()
        pending = prefetch.submit(draw)
        x = _tensor(images, args.device)
        return _loss(model, x, vectors, args.cell_loss_weight), len(images)

    metric = "nll" if args.kind == "axes" else "mean_deg"
    state = run_epochs(
        args,
        workdir,
        model,
        optimizer,
        rng,
        step,
        lambda: validate(model, selection, args.device),
        metric,
    )
    prefetch.shutdown(cancel_futures=True)
    if args.export:
        export_upright(model.cpu(), Path(args.export), args.input_size, state)
        print(f"exported {args.export}", flush=True)
    return 0
