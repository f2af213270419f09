"""``upright360 train-views``: the views model (``service.inference.views``), trained on this
machine's CPU in three resumable stages under ``--workdir``.

1. ``crops``: the crop bank (``training.view_data``) of the training split, by part: ``fit``
   (the fit fold, less ``camera/``'s photos), ``selection`` (the selection fold), ``camera``
   (``camera/``'s training photos, kept for calibration and reports) and ``synthetic`` scenes.
2. ``features``: the ImageNet EfficientNet-Lite0's stem and first ``--tap`` blocks, frozen, run
   once over every crop; their outputs are cached (float16).
3. ``train``: the remaining blocks, the head convolution and a linear layer over the six
   camera axes, trained with cross-entropy on the cached features of ``fit`` and
   ``synthetic`` (AdamW, a one-cycle schedule, one checkpoint per epoch); the first epoch with
   the best frame accuracy on ``selection`` is kept. Then, on the held-out captures
   (``selection`` and ``camera``), the power on the views' summed log probabilities
   (``evidence_power``) is fitted by maximum likelihood of the true frame axis, and the
   posterior from which two faces answer alone (``first_sure``, ``fit_first_sure``); the whole
   network is exported to ``--out`` with its manifest.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from service.evaluation import datasets, poses
from service.inference import preprocess
from service.inference.axis import AXES, AXIS_NAMES
from service.inference.manifest import write_manifest
from service.inference.views import (
    ALL_FACES,
    FACE_PERMS,
    FACES,
    first_faces,
    log_evidence,
    on_frame_axes,
)
from service.io import pixels
from service.pipeline.orientation import softmax
from service.synthetic import generate
from training.backbone import pretrained_lite
from training.export import export_onnx, input_spec
from training.view_data import CropSource, build_crop_bank, open_crop_bank

SYNTHETIC_SEED = 9_000_000  # the views' synthetic scenes (upright 1e6, depth 2e6-4e6, ... 8e6)
SOURCE_HW = (512, 1024)  # sources are tilted and captured at the views' working size
TRAIN_PARTS = ("fit", "synthetic")
SURE_GRID = (0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9999)


def crop_sources(args: argparse.Namespace) -> list[CropSource]:
    """The bank's sources: the training split's real panoramas by part, then synthetic scenes."""

    def real(panorama: datasets.RealPanorama) -> np.ndarray:
        return pixels.resize_image(poses.load_rgb_panorama(panorama.path), SOURCE_HW)

    def scene(seed: int, kind: str) -> np.ndarray:
        return generate(seed, height=SOURCE_HW[0], kind=kind).rgb

    folds = datasets.training_folds(*args.data)
    sources = []
    for fold, panoramas in folds.items():
        for p in panoramas:
            part = "camera" if datasets.from_camera_folder(p) else fold
            count = args.captures if part == "fit" else args.held_out_captures
            sources.append(CropSource(p.path.name, part, p.kind, count, lambda p=p: real(p)))
    for i in range(args.synthetic):
        kind = "indoor" if i % 2 else "outdoor"
        seed = SYNTHETIC_SEED + i
        loader = lambda seed=seed, kind=kind: scene(seed, kind)  # noqa: E731
        sources.append(
            CropSource(f"synthetic-{seed}", "synthetic", kind, args.synthetic_captures, loader)
        )
    return sources


class ViewsNet(nn.Module):
    """The ImageNet EfficientNet-Lite0, global average pooling, dropout and a linear layer
    over the six camera axes (``AXES`` order); ``forward`` gives probabilities. ``bottom``:
    the stem and the first ``tap`` blocks, frozen (their output is what the features stage
    caches); ``top``: the rest, trained from the cached features."""

    def __init__(self, tap: int = 11, dropout: float = 0.3, drop_connect: float = 0.2) -> None:
        super().__init__()
        net = pretrained_lite("lite0")
        self.stem = nn.Sequential(net._conv_stem, net._bn0, net._swish)
        self.lower = net._blocks[:tap]
        self.upper = net._blocks[tap:]
        self.head = nn.Sequential(net._conv_head, net._bn1, net._swish)
        self.dropout = nn.Dropout(dropout)
        self.fc = nn.Linear(net._conv_head.out_channels, len(AXES))
        self.drop_rates = [
            drop_connect * (tap + i) / len(net._blocks) for i in range(len(self.upper))
        ]
        for module in (self.stem, self.lower):
            module.requires_grad_(False)

    def bottom(self, x: torch.Tensor) -> torch.Tensor:
        """The frozen part's output of normalised (N, 3, S, S) views."""
        x = self.stem(x)
        for block in self.lower:
            x = block(x)
        return x

    def top(self, features: torch.Tensor) -> torch.Tensor:
        """Logits (N, 6) of the frozen part's ``features``."""
        x = features
        for block, rate in zip(self.upper, self.drop_rates, strict=True):
            x = block(x, drop_connect_rate=rate if self.training else None)
        return self.fc(self.dropout(self.head(x).mean(dim=(2, 3))))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.top(self.bottom(x)), dim=1)


def cache_features(workdir: Path, model: ViewsNet, batch_size: int) -> np.ndarray:
    """The frozen part's output over every crop of the bank, float16, cached as
    ``features.npy`` in chunks (resumed after the last complete one)."""
    bank = open_crop_bank(workdir / "crops")
    model.eval()
    with torch.no_grad():
        shape = tuple(model.bottom(torch.zeros(1, 3, *bank.crops.shape[1:3])).shape[1:])
    path, progress = workdir / "features.npy", workdir / "features.json"
    mode = "r+" if path.is_file() else "w+"
    features = np.lib.format.open_memmap(
        path, mode=mode, dtype=np.float16, shape=(len(bank.crops), *shape)
    )
    done = json.loads(progress.read_text())["done"] if progress.is_file() else 0
    for start in tqdm(range(done, len(bank.crops), batch_size), desc="features"):
        rows = slice(start, min(start + batch_size, len(bank.crops)))
        x = torch.from_numpy(preprocess.normalise(np.asarray(bank.crops[rows])))
        with torch.no_grad():
            features[rows] = model.bottom(x).numpy().astype(np.float16)
        if (start // batch_size) % 20 == 19 or rows.stop == len(bank.crops):
            features.flush()
            progress.write_text(json.dumps({"done": rows.stop}))
    return np.load(path, mmap_mode="r")


def captures_on_frame_axes(probabilities: np.ndarray) -> np.ndarray:
    """(C, 6 faces, 6) probabilities on the frame's axes of C captures' (C * 6, 6) view
    probabilities, the faces of a capture consecutive (as ``ViewJudge.judge`` moves them)."""
    per_face = probabilities.reshape(-1, len(FACES), len(AXES))
    return on_frame_axes(per_face, ALL_FACES)


def frame_truth(labels: np.ndarray) -> np.ndarray:
    """(C,) the frame axis nearest the true up of each capture, from its faces' classes."""
    return FACE_PERMS[0][labels[:: len(FACES)]]


def fit_first_sure(
    per_view: np.ndarray, truth: np.ndarray, power: float
) -> tuple[float | None, float]:
    """The lowest posterior in ``SURE_GRID`` at which two side faces of a candidate axis
    (``views.first_faces``), weighed by ``power``, never confirm a wrong axis over these
    captures ((C, 6, 6) on the frame's axes), and the share of captures whose true axis they
    confirm at it (None and 0 where every grid value confirms a wrong one)."""
    confirmed = np.zeros((len(truth), len(AXES)))  # each axis's posterior from its first faces
    for axis in range(len(AXES)):
        z = power * log_evidence(per_view[:, list(first_faces(axis))])
        confirmed[:, axis] = softmax(z)[:, axis]
    rows = np.arange(len(truth))
    wrong = np.ones(confirmed.shape, bool)
    wrong[rows, truth] = False
    for sure in SURE_GRID:
        if not np.any((confirmed >= sure) & wrong):
            return sure, float(np.mean(confirmed[rows, truth] >= sure))
    return None, 0.0


def fit_power(evidence: np.ndarray, truth: np.ndarray) -> float:
    """The power b maximising the mean log of softmax(b E) at the true axis (a grid)."""
    grid = np.round(np.arange(0.02, 2.0001, 0.02), 2)

    def log_likelihood(b: float) -> float:
        z = b * evidence
        z = z - z.max(axis=1, keepdims=True)
        log_p = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
        return float(log_p[np.arange(len(truth)), truth].mean())

    return float(max(grid, key=log_likelihood))


def predict_features(model: ViewsNet, features: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(len(rows), 6) probabilities of the cached ``features`` at ``rows``."""
    model.eval()
    out = []
    with torch.no_grad():
        for start in range(0, len(rows), 256):
            x = torch.from_numpy(np.asarray(features[rows[start : start + 256]], np.float32))
            out.append(torch.softmax(model.top(x), dim=1).numpy())
    return np.concatenate(out) if out else np.zeros((0, len(AXES)))


def report(model: ViewsNet, features: np.ndarray, bank, part: str) -> dict:
    """Per-view and per-frame accuracy (the evidence's argmax) on one part of the bank, with
    the captures' probabilities on the frame's axes (``per_view``) and true axes."""
    rows = bank.part(part)
    if not rows.size:
        return {}
    probabilities = predict_features(model, features, rows)
    labels = bank.labels[rows]
    per_view = captures_on_frame_axes(probabilities)
    chosen = np.argmax(log_evidence(per_view), axis=1)
    truth = frame_truth(labels)
    return {
        "views": int(rows.size),
        "view_accuracy": float(np.mean(np.argmax(probabilities, 1) == labels)),
        "frames": int(truth.size),
        "frame_accuracy": float(np.mean(chosen == truth)),
        "frames_upside_down": float(np.mean(chosen == (truth ^ 1))),
        "per_view": per_view,
        "truth": truth,
    }


def train(args: argparse.Namespace, workdir: Path, model: ViewsNet, features: np.ndarray) -> dict:
    """Train the top on the cached features of ``TRAIN_PARTS`` (checkpoint per epoch, resumed);
    returns the best epoch's record, its weights in ``best.pt``."""
    bank = open_crop_bank(workdir / "crops")
    labels = torch.from_numpy(bank.labels)
    rows = np.concatenate([bank.part(p) for p in TRAIN_PARTS])
    parameters = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(parameters, lr=args.lr, weight_decay=args.weight_decay)
    steps = args.epochs * math.ceil(len(rows) / args.batch_size)
    scheduler = torch.optim.lr_scheduler.OneCycleLR(
        optimizer, args.lr, total_steps=steps, pct_start=0.1
    )
    last, best_path = workdir / "last.pt", workdir / "best.pt"
    state = {"epoch": 0, "history": [], "best": -1.0}
    if last.is_file():
        saved = torch.load(last, weights_only=False)
        model.load_state_dict(saved["model"])
        optimizer.load_state_dict(saved["optimizer"])
        scheduler.load_state_dict(saved["scheduler"])
        state = saved["state"]
    rng = np.random.default_rng([args.seed, state["epoch"]])
    for epoch in range(state["epoch"], args.epochs):
        model.train()
        order = rng.permutation(rows)
        total = 0.0
        bar = tqdm(range(0, len(order), args.batch_size), desc=f"epoch {epoch + 1}")
        for start in bar:
            batch = np.sort(order[start : start + args.batch_size])  # sorted: memmap reads
            x = torch.from_numpy(np.asarray(features[batch], np.float32))
            loss = nn.functional.cross_entropy(model.top(x), labels[batch])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            scheduler.step()
            total += loss.item() * len(batch)
        record = {"epoch": epoch + 1, "loss": total / len(order)}
        for part in ("selection", "camera"):
            found = report(model, features, bank, part)
            record.update({f"{part}_{k}": v for k, v in found.items() if np.isscalar(v)})
        print(json.dumps(record), flush=True)
        state["history"].append(record)
        state["epoch"] = epoch + 1
        if record["selection_frame_accuracy"] > state["best"]:
            state["best"] = record["selection_frame_accuracy"]
            torch.save(model.state_dict(), best_path)
        checkpoint = {
            "model": model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            "state": state,
        }
        torch.save(checkpoint, last.with_suffix(".tmp"))
        last.with_suffix(".tmp").replace(last)
    return state


def export(args: argparse.Namespace, workdir: Path, model: ViewsNet, features: np.ndarray) -> None:
    """The best epoch's network as ONNX at ``--out``, with its manifest: the views' field of
    view, the evidence power and the two faces' threshold fitted on the held-out captures."""
    bank = open_crop_bank(workdir / "crops")
    model.load_state_dict(torch.load(workdir / "best.pt", weights_only=True))
    found = report(model, features, bank, "selection")
    camera = report(model, features, bank, "camera")
    held_out = np.concatenate([found["per_view"], camera["per_view"]])
    truth = np.concatenate([found["truth"], camera["truth"]])
    power = fit_power(log_evidence(held_out), truth)
    first_sure, first_share = fit_first_sure(held_out, truth, power)
    out = Path(args.out)
    export_onnx(model.eval(), out, (args.size, args.size), "axes")
    state = torch.load(workdir / "last.pt", weights_only=False)["state"]
    write_manifest(
        out.with_suffix(".json"),
        {
            "name": "viewsup",
            "task": "upright_views",
            "file": out.name,
            "input": input_spec((args.size, args.size)),
            "output": {
                "name": "axes",
                "kind": "view_axis_probabilities",
                "axes": list(AXIS_NAMES),
                "frame": "the view's camera: +x forward, +y image left, +z image up",
                "fov_deg": bank.fov_deg,
            },
            "evidence_power": {"any": power, "upright": power},
            "first_sure": first_sure,
            "model_card": "UPRIGHT_MODEL_CARD.md",
            "training": {
                "epochs": state["epoch"],
                "best_selection_frame_accuracy": state["best"],
                "selection_frames": found["frames"],
                "camera_frame_accuracy": camera.get("frame_accuracy"),
                "camera_frames": camera.get("frames"),
                "first_faces_confirm_share": first_share,
                "history": state["history"],
            },
        },
    )
    print(
        f"evidence power {power:.2f}; the first two faces answer alone from {first_sure} "
        f"({first_share:.1%} of held-out captures); wrote {out}"
    )


def run(args: argparse.Namespace) -> int:
    """The ``train-views`` command (arguments in ``service.cli.training``)."""
    workdir = Path(args.workdir).expanduser()
    torch.set_num_threads(args.threads or torch.get_num_threads())
    torch.manual_seed(args.seed)  # dropout and drop-connect
    stages = ("crops", "features", "train") if args.stage == "all" else (args.stage,)
    if "crops" in stages:
        build_crop_bank(workdir / "crops", crop_sources(args), args.fov, args.size, args.seed)
    if "features" not in stages and "train" not in stages:
        return 0
    model = ViewsNet(args.tap, args.dropout)
    features = cache_features(workdir, model, args.batch_size)
    if "train" in stages:
        train(args, workdir, model, features)
        export(args, workdir, model, features)
    return 0
