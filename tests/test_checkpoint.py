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
