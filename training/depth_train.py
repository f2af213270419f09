"""``upright360 train-depth``: the 360 depth model on upright synthetic scenes, resumable.

Loss: scale-invariant log loss (Eigen, variance weight 0.85) + a log-depth gradient loss on
synthetic scenes (a share of them turned by a small tilt, ``depth_data.small_tilt``); with
``--real DIR ...`` also the terms of ``depth_real_terms`` on real panoramas without depth.
Validation: Abs Rel after median scaling on held-out scenes (seeds disjoint from training),
after the batch-norm statistics are re-estimated on ``--bn-samples`` training samples
(``training.batch_norm``; the export re-estimates them the same way).
The export calibrates the manifest's ``scale`` on those scenes (``global_scale``) and judges
``metric`` with it. ``--init-onnx FILE --frozen-norms`` starts a new workdir from an exported
model (``training.onnx_weights``) and trains it with every batch norm frozen (nothing is
re-estimated then); with ``--max-samples 0`` it writes that model as ``last.pt``, e.g. as the
base of ``average-checkpoints``.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

from service.evaluation.depth_metrics import depth_metrics, global_scale
from service.inference import preprocess
from training import augment, batch_norm, onnx_weights
from training.depth_data import build_depth_cache, depth_batches, small_tilt
from training.depth_model import DepthNet, gradient_loss, scale_invariant_loss
from training.depth_real_terms import load_real, real_terms
from training.export import export_depth
from training.loop import run_epochs

TRAIN_FIRST_SEED = 2_000_000
VAL_FIRST_SEED = 3_000_000  # eval-depth uses seeds from 4_000_000 on
BN_BATCH = 16  # samples per batch when the batch-norm statistics are re-estimated


def predict(model: DepthNet, rgb: np.ndarray, device: str) -> np.ndarray:
    """Depth (N, H, W) float32 metres for RGB uint8 (N, H, W, 3), in batches of 8."""
    model.eval()
    out = []
    with torch.no_grad():
        for start in range(0, len(rgb), 8):
            x = torch.from_numpy(preprocess.normalise(np.asarray(rgb[start : start + 8])))
            out.append(model(x.to(device))[:, 0].cpu().numpy())
    return np.concatenate(out)


def run(args: argparse.Namespace) -> int:
    """Train (or resume) and export the best model as ONNX with its manifest."""
    if args.init_onnx and not args.frozen_norms:
        raise ValueError(
            "--init-onnx: an exported network has its batch norms folded in, with no "
            "statistics to re-estimate; train it with --frozen-norms"
        )
    workdir = Path(args.workdir or Path.home() / ".cache/upright360/depth")
    workdir.mkdir(parents=True, exist_ok=True)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    height = args.height
    train = build_depth_cache(
        workdir / f"train-{height}-{args.scenes}", args.scenes, TRAIN_FIRST_SEED, height, args.kind
    )
    val = build_depth_cache(
        workdir / f"val-{height}-{args.val_scenes}",
        args.val_scenes,
        VAL_FIRST_SEED,
        height,
        args.kind,
    )
    model = DepthNet(
        frozen_blocks=args.frozen_blocks, frozen_norms=args.frozen_norms, encoder=args.encoder
    )
    model = model.to(args.device)
    trainable = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=args.lr, weight_decay=1e-4)
    rng = np.random.default_rng(args.seed)
    stream = depth_batches(train, args.batch_size, rng)
    real = load_real(args.real, height) if args.real else None

    def augmented(
        batch: tuple[np.ndarray, np.ndarray], generator: np.random.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A batch as the model trains on it (small tilts, photometric jitter): the
        normalised input and the depth (N, 1, H, W)."""
        pairs = [
            small_tilt(image, depth, generator, args.tilt_max_deg, args.tilt_share)
            for image, depth in zip(*batch, strict=True)
        ]
        images = np.stack([augment.photometric(image, generator) for image, _ in pairs])
        x = torch.from_numpy(preprocess.normalise(images)).to(args.device)
        target = torch.from_numpy(np.stack([depth for _, depth in pairs])[:, None]).to(args.device)
        return x, target

    def step() -> tuple[torch.Tensor, int]:
        x, target = augmented(next(stream), rng)
        log_depth = model.log_depth(x)
        loss = scale_invariant_loss(log_depth, target) + 0.5 * gradient_loss(log_depth, target)
        if real is not None:
            consistency, plane = real_terms(
                model,
                real,
                rng,
                args.real_batch,
                args.tilt_max_deg,
                args.device,
                decoder_only=args.real_decoder_only,
                plane_trim=args.plane_trim,
            )
            loss = loss + args.consistency_weight * consistency + args.plane_weight * plane
        return loss, len(x)

    def statistics_batches() -> Iterator[torch.Tensor]:
        """``--bn-samples`` training samples as in ``step`` (the same ones each time)."""
        bn_rng = np.random.default_rng(args.seed + 1)
        size = min(BN_BATCH, len(train))
        batches = depth_batches(train, size, bn_rng)
        for _ in range(max(1, args.bn_samples // size)):
            yield augmented(next(batches), bn_rng)[0]

    reestimated = args.bn_samples and not args.frozen_norms

    def validate() -> dict[str, float]:
        if reestimated:
            batch_norm.reestimate(model, statistics_batches())
        return depth_metrics(predict(model, val.rgb, args.device), np.asarray(val.depth))

    def import_weights() -> None:
        """``--init-onnx``: the weights of an exported model (``training.onnx_weights``)."""
        example = torch.zeros(1, 3, height, 2 * height)
        onnx_weights.load_folded(model.cpu(), Path(args.init_onnx), example)
        model.to(args.device)
        print(f"weights from {args.init_onnx}", flush=True)

    state = run_epochs(
        args,
        workdir,
        model,
        optimizer,
        rng,
        step,
        validate,
        "abs_rel",
        keep=args.export_checkpoint,
        resume_lr=args.resume_lr,
        start=import_weights if args.init_onnx else None,
    )
    if args.export:
        if reestimated:  # best.pt holds the statistics it was validated with
            batch_norm.reestimate(model, statistics_batches())
        state = {**state, "exported": args.export_checkpoint}
        preds, gts = predict(model, val.rgb, args.device), np.asarray(val.depth)
        scale = global_scale(preds, gts)
        metrics = depth_metrics(scale * preds, gts)
        hw = (height, 2 * height)
        export_depth(model.cpu(), Path(args.export), hw, state, metrics, scale, args.views)
        print(f"exported {args.export}", flush=True)
    return 0
