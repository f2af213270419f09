"""Whether the views model could place a line-free answer's tilt, two ways, on training-side
data only. Kept as the record of an idea that was not shipped.

1. ``--part score``: the shipped views model's summed log evidence for a frame's +z from its
   four side faces, at candidate ups 0, 2, 4, 6, 9 and 12 degrees from the true up (each
   offset at four azimuths 90 degrees apart, from a random start), on the outdoor panoramas
   of ``datasets.held_out_fold`` (3 trials each): the mean by offset, and how often the true
   up scores at least as well as the candidates 2 and 4 degrees off.
2. ``--part head``: a regression head trained on a ``train-views`` work folder's cached
   features (the frozen stem and blocks, 112 x 14 x 14): two convolutions, a hidden layer and
   the up vector in each view's camera frame, loss 2(1 - cos), AdamW and a one-cycle schedule,
   on the ``fit`` and ``synthetic`` crops; each epoch scored on the ``selection`` and
   ``camera`` crops, by the median error over the crops whose frame was turned by 2.5 degrees
   or more, against that turn itself (the nearest axis's error).

    python -m bench.probe_view_tilt --part score --data D
    python -m bench.probe_view_tilt --part head --workdir ~/.cache/upright360/views [--epochs 30]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from service.evaluation import datasets, poses
from service.geometry import sphere
from service.inference.axis import AXES, UP_AXIS
from service.inference.views import ViewJudge, working_image

OFFSETS_DEG = (0, 2, 4, 6, 9, 12)
SIDE_FACES = (0, 1, 2, 3)  # the faces along the frame's +x, -x, +y, -y
TURNED_DEG = 2.5  # crops whose frame was turned at least this far


def tilt_score(data: list[str], trials: int = 3) -> None:
    """Part 1: the +z evidence by offset from the true up (see the module's docstring)."""
    train, _ = datasets.split_real(datasets.real_panoramas(*data))
    panoramas = [p for p in datasets.held_out_fold(train) if p.kind == "outdoor"]
    judge = ViewJudge.from_models_dir()
    rng = np.random.default_rng(0)
    by_offset: dict[int, list[float]] = {o: [] for o in OFFSETS_DEG}
    wins = 0
    for panorama in panoramas:
        working = working_image(poses.load_rgb_panorama(panorama.path))
        for _ in range(trials):
            start = rng.uniform(0.0, 2.0 * math.pi)
            scores = {}
            for offset in OFFSETS_DEG:
                tilt = math.radians(offset)
                found = []
                for k in range(4 if offset else 1):
                    azimuth = start + k * math.pi / 2.0
                    up = [
                        math.sin(tilt) * math.cos(azimuth),
                        math.sin(tilt) * math.sin(azimuth),
                        math.cos(tilt),
                    ]
                    evidence = judge.judge(working, sphere.align_rotation(up), faces=SIDE_FACES)
                    found.append(evidence.log_evidence[UP_AXIS])
                scores[offset] = float(np.mean(found))
                by_offset[offset].append(scores[offset])
            wins += scores[0] >= max(scores[2], scores[4])
        print(panorama.path.name, {o: round(v[-1], 2) for o, v in by_offset.items()}, flush=True)
    means = {o: round(float(np.mean(v)), 3) for o, v in by_offset.items()}
    print(f"{len(panoramas)} outdoor panoramas; mean +z log evidence by offset (deg): {means}")
    print(
        f"the true up scores at least as well as 2 and 4 deg off in {wins} of "
        f"{len(panoramas) * trials}"
    )


def regression_head(workdir: Path, epochs: int) -> None:
    """Part 2: a regression head on the cached features (see the module's docstring)."""
    import torch
    from torch import nn

    from training.view_data import open_crop_bank

    torch.set_num_threads(2)
    torch.manual_seed(0)
    bank = open_crop_bank(workdir / "crops")
    features = np.load(workdir / "features.npy", mmap_mode="r")
    up = np.array(bank.up, np.float32)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    fit = np.sort(np.concatenate([bank.part("fit"), bank.part("synthetic")]))
    held_out = {part: bank.part(part) for part in ("selection", "camera")}
    head = nn.Sequential(
        nn.Conv2d(112, 96, 3, padding=1), nn.BatchNorm2d(96), nn.ReLU(),
        nn.Conv2d(96, 64, 3, stride=2, padding=1), nn.BatchNorm2d(64), nn.ReLU(),
        nn.Flatten(), nn.Linear(64 * 7 * 7, 128), nn.ReLU(), nn.Dropout(0.2), nn.Linear(128, 3),
    )  # fmt: skip
    optimiser = torch.optim.AdamW(head.parameters(), lr=2e-3, weight_decay=0.01)
    batch = 128
    schedule = torch.optim.lr_scheduler.OneCycleLR(
        optimiser, max_lr=2e-3, total_steps=epochs * math.ceil(len(fit) / batch)
    )

    def predict(rows: np.ndarray) -> np.ndarray:
        head.eval()
        out = []
        with torch.no_grad():
            for start in range(0, len(rows), 512):
                x = torch.from_numpy(features[rows[start : start + 512]].astype(np.float32))
                out.append(nn.functional.normalize(head(x), dim=1).numpy())
        return np.concatenate(out)

    rng = np.random.default_rng(0)
    for epoch in range(epochs):
        head.train()
        order, total = rng.permutation(fit), 0.0
        for start in range(0, len(order), batch):
            rows = order[start : start + batch]
            x = torch.from_numpy(features[np.sort(rows)].astype(np.float32))
            y = torch.from_numpy(up[np.sort(rows)])
            loss = (2.0 * (1.0 - (nn.functional.normalize(head(x), dim=1) * y).sum(1))).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            total += loss.item() * len(rows)
        line = f"epoch {epoch + 1}: loss {total / len(order):.4f}"
        for part, rows in held_out.items():
            truth = up[rows]
            error = np.degrees(np.arccos(np.clip((predict(rows) * truth).sum(1), -1.0, 1.0)))
            nearest = AXES[np.argmax(truth @ AXES.T, axis=1)]
            turn = np.degrees(np.arccos(np.clip((nearest * truth).sum(1), -1.0, 1.0)))
            turned = turn >= TURNED_DEG
            line += (
                f" | {part}: median {np.median(error):.2f}; turned >= {TURNED_DEG}: "
                f"{np.median(error[turned]):.2f} against the turn {np.median(turn[turned]):.2f}"
            )
        print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=["score", "head"], required=True)
    parser.add_argument("--data", nargs="+", default=[])
    parser.add_argument("--workdir", type=Path, default=Path("~/.cache/upright360/views"))
    parser.add_argument("--epochs", type=int, default=30)
    args = parser.parse_args()
    if args.part == "score":
        tilt_score(args.data)
    else:
        regression_head(args.workdir.expanduser(), args.epochs)


if __name__ == "__main__":
    main()
