"""Whether the views model's features could also give the up vector within each view: a
ridge regression from the trained network's pooled features (the frozen stem and blocks,
then its trained top) to the up vector in the view's camera frame, fitted on 12,000 random
``fit`` crops of a ``train-views`` work folder and scored on its ``selection`` and
``camera`` crops (angle between the regressed and the true up, against the frame axis's own
error, the crops' jitter). Kept as the record of an idea that was not shipped.

    python -m bench.probe_view_vector --workdir ~/.cache/upright360/views
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from service.inference.axis import AXES
from training.view_data import open_crop_bank
from training.view_train import ViewsNet


def pooled(model: ViewsNet, features: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(len(rows), 1280) pooled features of the cached ``features`` at ``rows``."""
    out = []
    with torch.no_grad():
        for start in range(0, len(rows), 128):
            x = torch.from_numpy(np.asarray(features[rows[start : start + 128]], np.float32))
            for block in model.upper:
                x = block(x)
            out.append(model.head(x).mean(dim=(2, 3)).numpy())
    return np.concatenate(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workdir", type=Path, required=True)
    parser.add_argument("--checkpoint", type=Path, default=None, help="default: best.pt")
    parser.add_argument("--tap", type=int, default=11)
    args = parser.parse_args()
    torch.set_num_threads(1)
    bank = open_crop_bank(args.workdir / "crops")
    model = ViewsNet(args.tap)
    state = torch.load(args.checkpoint or args.workdir / "best.pt", weights_only=True)
    model.load_state_dict(state)
    model.eval()
    features = np.load(args.workdir / "features.npy", mmap_mode="r")
    up = np.asarray(bank.up)
    kinds = np.array([s["kind"] for s in bank.sources])[np.asarray(bank.source)]
    fit = np.sort(np.random.default_rng(0).choice(bank.part("fit"), 12000, replace=False))
    x_fit = pooled(model, features, fit)
    mean, std = x_fit.mean(0), x_fit.std(0) + 1e-6

    def design(x: np.ndarray) -> np.ndarray:
        return np.hstack([(x - mean) / std, np.ones((len(x), 1))])

    held_out = {part: bank.part(part) for part in ("selection", "camera")}
    pooled_held_out = {part: pooled(model, features, rows) for part, rows in held_out.items()}
    for ridge in (10.0, 100.0, 1000.0):
        a = design(x_fit)
        weights = np.linalg.solve(a.T @ a + ridge * np.eye(a.shape[1]), a.T @ up[fit])
        for part, rows in held_out.items():
            predicted = design(pooled_held_out[part]) @ weights
            predicted /= np.linalg.norm(predicted, axis=1, keepdims=True)
            truth = up[rows]
            error = np.degrees(np.arccos(np.clip((predicted * truth).sum(1), -1, 1)))
            axis = AXES[np.argmax(truth @ AXES.T, 1)]
            jitter = np.degrees(np.arccos(np.clip((axis * truth).sum(1), -1, 1)))
            side = np.argmax(truth @ AXES.T, 1) >= 2  # the up in the image plane
            for name, inside in (
                ("side views", side),
                ("side views, outdoor", side & (kinds[rows] == "outdoor")),
                ("views up or down", ~side),
            ):
                print(
                    f"ridge {ridge:6.0f} {part:9s} {name:20s} n {inside.sum():5d}: median "
                    f"{np.median(error[inside]):5.2f} deg, 80th percentile "
                    f"{np.percentile(error[inside], 80):5.2f}; the frame axis (the jitter) "
                    f"{np.median(jitter[inside]):5.2f}"
                )


if __name__ == "__main__":
    main()
