"""``upright360 average-checkpoints``: one checkpoint from several fine-tunes of a common one.

The weights written are ``base + sum_i w_i * (branch_i - base)`` (task arithmetic; with every
w_i = 1 / (n + 1) for n branches, the mean of the base and the branches, a "model soup").
Every floating-point tensor of the model is combined; integer buffers (batch-norm batch
counts) come from the base. The rest of the base checkpoint (optimizer, scheduler, random
state, training state) is kept, so ``train-depth`` in a workdir holding the result as
``last.pt`` with ``--max-samples`` at its sample count trains nothing and exports it, with its
batch-norm statistics re-estimated (``training.batch_norm``): the running statistics of an
average are not the statistics of the averaged network.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from training.checkpoint import save_whole


def combine(
    base: dict[str, torch.Tensor], branches: list[tuple[dict[str, torch.Tensor], float]]
) -> dict[str, torch.Tensor]:
    """``base + sum w * (branch - base)`` over the floating-point tensors of state dicts that
    share the base's keys and shapes; other tensors as in ``base``."""
    for branch, _ in branches:
        if branch.keys() != base.keys():
            raise ValueError("the checkpoints hold different models (their state keys differ)")
        for key, value in base.items():
            if branch[key].shape != value.shape:
                raise ValueError(f"{key}: shape {tuple(branch[key].shape)} != {tuple(value.shape)}")
    out = {}
    for key, value in base.items():
        if not value.is_floating_point():
            out[key] = value.clone()
            continue
        combined = value.double()
        for branch, weight in branches:
            combined = combined + weight * (branch[key].double() - value.double())
        out[key] = combined.to(value.dtype)
    return out


def run(args: argparse.Namespace) -> int:
    """Write ``args.out``: the base checkpoint with its model weights combined."""
    try:
        adds = [(path, float(weight)) for path, weight in args.add]
    except ValueError as exc:
        raise ValueError(f"--add CHECKPOINT WEIGHT: the weight must be a number ({exc})") from exc
    checkpoint = torch.load(args.base, map_location="cpu", weights_only=False)
    branches = [
        (torch.load(path, map_location="cpu", weights_only=False)["model"], weight)
        for path, weight in adds
    ]
    checkpoint["model"] = combine(checkpoint["model"], branches)
    checkpoint["state"] = {
        **checkpoint["state"],
        "combined_from": {"base": str(args.base), "add": [list(add) for add in adds]},
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_whole(checkpoint, out)
    print(f"wrote {out}", flush=True)
    return 0
