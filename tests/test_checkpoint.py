"""Training checkpoints survive a run killed while it saves (training extra)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from training.checkpoint import Checkpoints  # noqa: E402


def training_objects(seed: int):
    torch.manual_seed(seed)
    model = torch.nn.Linear(3, 2)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer)
    return model, optimizer, scheduler, np.random.default_rng(seed)


def test_a_save_killed_halfway_leaves_the_last_checkpoint_whole(tmp_path, monkeypatch):
    checkpoints = Checkpoints(tmp_path)
    model, optimizer, scheduler, rng = training_objects(0)
    checkpoints.save(model, optimizer, scheduler, rng, {"samples": 2000}, {}, improved=True)
    saved = model.weight.detach().clone()

    real_write = Path.write_bytes

    def killed_while_writing(path: Path, data: bytes) -> int:
        real_write(path, data[: len(data) // 2])  # the process dies with half the file written
        raise KeyboardInterrupt

    with torch.no_grad():
        model.weight.add_(1.0)
    monkeypatch.setattr(Path, "write_bytes", killed_while_writing)
    with pytest.raises(KeyboardInterrupt):
        checkpoints.save(model, optimizer, scheduler, rng, {"samples": 4000}, {}, improved=True)
    monkeypatch.undo()

    fresh, fresh_optimizer, fresh_scheduler, fresh_rng = training_objects(1)
    state = Checkpoints(tmp_path).resume(fresh, fresh_optimizer, fresh_scheduler, fresh_rng, "cpu")
    assert state == {"samples": 2000}
    torch.testing.assert_close(fresh.weight.detach(), saved)
    Checkpoints(tmp_path).load_best(fresh)
    torch.testing.assert_close(fresh.weight.detach(), saved)


def test_run_epochs_resumes_with_a_new_learning_rate_and_keeps_last_or_best(tmp_path):
    """A second phase resumes where the first stopped, at ``resume_lr``; ``keep`` says which
    weights the model holds at the end."""
    import argparse

    from training.loop import run_epochs

    args = argparse.Namespace(
        lr_factor=0.5,
        lr_patience=10,
        max_samples=8,
        max_minutes=0,
        epoch_samples=4,
        batch_size=4,
        device="cpu",
    )
    x, y = torch.ones(4, 3), torch.zeros(4, 2)
    scores = iter([3.0, 1.0, 2.0, 2.5])  # validation: best after the second epoch

    def phase(model, optimizer, keep, resume_lr=None):
        def step():
            return torch.nn.functional.mse_loss(model(x), y), 4

        rng = np.random.default_rng(0)
        return run_epochs(
            args,
            tmp_path,
            model,
            optimizer,
            rng,
            step,
            lambda: {"m": next(scores)},
            "m",
            keep=keep,
            resume_lr=resume_lr,
        )

    model, optimizer, _, _ = training_objects(0)
    assert phase(model, optimizer, "best")["samples"] == 8
    args.max_samples = 16
    model, optimizer, _, _ = training_objects(1)
    state = phase(model, optimizer, "last", resume_lr=0.01)
    assert (
        state["samples"] == 16 and [r["lr"] for r in state["history"]] == [[0.1]] * 2 + [[0.01]] * 2
    )
    last = torch.load(tmp_path / "last.pt", weights_only=False)["model"]["weight"]
    best = torch.load(tmp_path / "best.pt", weights_only=False)["model"]["weight"]
    torch.testing.assert_close(model.weight.detach(), last)
    assert not torch.equal(last, best)
