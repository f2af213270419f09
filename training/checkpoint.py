"""Checkpoints that make every training command resumable: run it again, it goes on."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import torch

from service.io.files import write_whole


class Checkpoints:
    """``last.pt`` after every epoch, ``best.pt`` when the validation metric improves."""

    def __init__(self, workdir: Path) -> None:
        self.last = workdir / "last.pt"
        self.best = workdir / "best.pt"

    def resume(
        self,
        model: torch.nn.Module,
        optimizer: torch.optim.Optimizer,
        scheduler: Any,
        rng: np.random.Generator,
        device: str,
    ) -> dict | None:
        """Load ``last.pt`` into the given objects; returns its training state, or None."""
        if not self.last.is_file():
            return None
        checkpoint = torch.load(self.last, map_location=device, weights_only=False)
        model.load_state_dict(checkpoint["model"])
        optimizer.load_state_dict(checkpoint["optimizer"])
        scheduler.load_state_dict(checkpoint["scheduler"])
        rng.bit_generator.state = checkpoint["rng"]
        return checkpoint["state"]

    def save(
        self,
        model: torch.nn.Module,
        optimizer: torch.optim.Optimizer,
        scheduler: Any,
        rng: np.random.Generator,
        state: dict,
        args: dict,
        improved: bool,
    ) -> None:
        checkpoint = {
            "model": model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            "rng": rng.bit_generator.state,
            "state": state,
            "args": args,
        }
        if improved:
            save_whole(checkpoint, self.best)
        save_whole(checkpoint, self.last)

    def load_best(self, model: torch.nn.Module) -> None:
        model.load_state_dict(
            torch.load(self.best, map_location="cpu", weights_only=False)["model"]
        )


def save_whole(checkpoint: dict, path: Path) -> None:
    """Write ``path`` whole (``service.io.files``): a run killed while saving keeps the
    previous checkpoint."""
    buffer = io.BytesIO()
    torch.save(checkpoint, buffer)
    write_whole(path, buffer.getvalue())
