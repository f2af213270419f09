"""``upright360 train-upright``: train VectorUp or AnglesUp, with checkpoints and resume.

One command line reproduces a shipped model. Everything the run needs (the pose caches, the
checkpoints, the log) lives in ``--workdir``; running the same command again resumes from the
last checkpoint. The same command with a larger ``--max-samples``, ``--real-poses`` and
``--device cuda`` is the full-size run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from service import datasets, preprocess, rotation
from service.upright import polar_azimuth_to_vector, vector_to_polar_azimuth
from training import augment, upright_data
from training.export import export_upright
from training.loop import run_epochs
from training.upright_model import (
    UprightNet,
    angles_loss,
    cell_vector_loss,
    unit,
    vector_loss,
)


def _tensor(images: np.ndarray, device: str) -> torch.Tensor:
    return torch.from_numpy(preprocess.normalise(images)).to(device)


def _loss(
    model: UprightNet, x: torch.Tensor, vectors: np.ndarray, cell_weight: float
) -> torch.Tensor:
    """The paper's loss on the model's output, plus ``cell_weight`` times the per-cell loss
    (spherical head only)."""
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


def predict_vectors(model: UprightNet, images: np.ndarray, device: str) -> np.ndarray:
    """Unit vectors (N, 3) from the torch model, in batches of 32, no augmentation."""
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
    rng = np.random.default_rng(args.seed)
    stream = mixed_batches(train_caches, args.batch_size, rng)

    def step() -> tuple[torch.Tensor, int]:
        images, vectors = augment.augment_batch(*next(stream), rng)
        x = _tensor(images, args.device)
        return _loss(model, x, vectors, args.cell_loss_weight), len(images)

    state = run_epochs(
        args,
        workdir,
        model,
        optimizer,
        rng,
        step,
        lambda: validate(model, val_cache, args.device),
        "mean_deg",
    )
    if args.export:
        export_upright(model.cpu(), Path(args.export), args.input_size, state)
        print(f"exported {args.export}", flush=True)
    return 0
