"""The epoch loop shared by every training command: train, validate, schedule, log, checkpoint.

An "epoch" is ``args.epoch_samples`` samples; after each one the validation metric drives
ReduceLROnPlateau, a line goes to ``log.jsonl`` and ``last.pt`` (and ``best.pt``) are saved,
so a killed run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from training.checkpoint import Checkpoints


def plain_args(args: argparse.Namespace) -> dict:
    """The command line as saved in checkpoints (without the handler)."""
    return {k: v for k, v in vars(args).items() if k != "func"}


def run_epochs(
    args: argparse.Namespace,
    workdir: Path,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    rng: np.random.Generator,
    step: Callable[[], tuple[torch.Tensor, int]],
    validate: Callable[[], dict[str, float]],
    metric: str,
    keep: str = "best",
    resume_lr: float | None = None,
    start: Callable[[], None] | None = None,
) -> dict:
    """Train until ``args.max_samples`` (or ``args.max_minutes``); returns the final state.

    ``step()`` returns (loss, batch size) for one batch; ``validate()`` the metrics, of which
    ``metric`` (lower is better) selects ``best.pt`` and drives the scheduler. ``keep``: the
    weights ``model`` holds at the end, ``best`` (``best.pt``) or ``last``. ``resume_lr``: on
    resuming, every parameter group's learning rate is set to it (a manual step of the
    schedule, e.g. for a fine-tuning phase); the scheduler goes on from there. ``start``: run
    when the workdir holds no checkpoint (e.g. weights imported from a file), after which the
    model is saved as ``last.pt`` at 0 samples, so that a run with ``max_samples`` 0 writes it.
    """
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
        optimizer, factor=args.lr_factor, patience=args.lr_patience
    )
    checkpoints = Checkpoints(workdir)
    state = checkpoints.resume(model, optimizer, scheduler, rng, args.device)
    if state is None:
        state = {"samples": 0, "best": float("inf"), "history": []}
        if start is not None:
            start()
            checkpoints.save(model, optimizer, scheduler, rng, state, plain_args(args), True)
    else:
        print(f"resumed from {checkpoints.last} at {state['samples']} samples", flush=True)
        if resume_lr is not None:
            for group in optimizer.param_groups:
                group["lr"] = resume_lr
    started = time.monotonic()
    with (workdir / "log.jsonl").open("a") as log:
        while state["samples"] < args.max_samples:
            model.train()
            losses, epoch_start = [], time.monotonic()
            for _ in range(max(1, args.epoch_samples // args.batch_size)):
                loss, count = step()
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                losses.append(loss.item())
                state["samples"] += count
            metrics = validate()
            scheduler.step(metrics[metric])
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
            improved = metrics[metric] < state["best"]
            state["best"] = min(state["best"], metrics[metric])
            checkpoints.save(model, optimizer, scheduler, rng, state, plain_args(args), improved)
            if args.max_minutes and (time.monotonic() - started) / 60 > args.max_minutes:
                print("stopping: --max-minutes reached", flush=True)
                break
    if keep == "best":
        checkpoints.load_best(model)
    return state
