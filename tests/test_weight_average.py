"""``average-checkpoints`` combines fine-tunes of one checkpoint (training extra)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from service.cli.main import main  # noqa: E402
from training.checkpoint import Checkpoints  # noqa: E402
from training.weight_average import combine  # noqa: E402


def small_model(seed: int) -> torch.nn.Module:
    """A layer and a batch norm whose running statistics and batch count differ per seed."""
    torch.manual_seed(seed)
    model = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4))
    model.train()
    for _ in range(seed + 1):
        model(torch.randn(8, 3))
    return model


def saved(model: torch.nn.Module, workdir, samples: int):
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer)
    state = {"samples": samples, "best": 1.0, "history": []}
    rng = np.random.default_rng(samples)
    Checkpoints(workdir).save(model, optimizer, scheduler, rng, state, {}, improved=False)
    return workdir / "last.pt"


def test_equal_weights_give_the_mean_and_integer_buffers_stay_the_bases():
    base, a, b = (small_model(seed).state_dict() for seed in (0, 1, 2))
    mean = combine(base, [(a, 0.5), (b, 0.5)])
    for key, value in base.items():
        if value.is_floating_point():
            torch.testing.assert_close(mean[key], (a[key] + b[key]) / 2)
        else:
            assert torch.equal(mean[key], value) and not torch.equal(mean[key], a[key])
    third = combine(base, [(a, 1 / 3), (b, 1 / 3)])
    weight = "0.weight"
    torch.testing.assert_close(third[weight], (base[weight] + a[weight] + b[weight]) / 3)
    unchanged = combine(base, [(a, 0.0)])
    assert all(torch.equal(unchanged[k], base[k]) for k in base)


def test_models_of_another_shape_are_refused():
    base = small_model(0).state_dict()
    other = torch.nn.Sequential(torch.nn.Linear(3, 5), torch.nn.BatchNorm1d(5)).state_dict()
    with pytest.raises(ValueError, match="shape"):
        combine(base, [(other, 0.5)])
    with pytest.raises(ValueError, match="keys"):
        combine(base, [(torch.nn.Linear(3, 4).state_dict(), 0.5)])


def test_the_command_writes_a_resumable_checkpoint_that_says_what_it_averages(tmp_path):
    paths = []
    for seed in (0, 1, 2):
        (tmp_path / str(seed)).mkdir()
        paths.append(saved(small_model(seed), tmp_path / str(seed), 1000 * (seed + 1)))
    out = tmp_path / "soup" / "last.pt"
    argv = ["average-checkpoints", str(out), "--base", str(paths[0])]
    assert main([*argv, "--add", str(paths[1]), "0.5", "--add", str(paths[2]), "0.5"]) == 0
    written = torch.load(out, weights_only=False)
    a, b = (torch.load(p, weights_only=False)["model"] for p in paths[1:])
    torch.testing.assert_close(written["model"]["0.bias"], (a["0.bias"] + b["0.bias"]) / 2)
    assert written["state"]["samples"] == 1000  # the base's training state goes on
    assert written["state"]["combined_from"]["add"] == [[str(paths[1]), 0.5], [str(paths[2]), 0.5]]

    model = small_model(5)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer)
    state = Checkpoints(out.parent).resume(
        model, optimizer, scheduler, np.random.default_rng(0), "cpu"
    )
    assert state["samples"] == 1000
    torch.testing.assert_close(model[0].bias.detach(), (a["0.bias"] + b["0.bias"]) / 2)


def test_the_command_refuses_a_weight_that_is_no_number_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    base = saved(small_model(0), tmp_path / "a", 1000)
    out = tmp_path / "soup.pt"
    assert main(["average-checkpoints", str(out), "--base", str(base), "--add", str(base), "x"])
    assert not out.exists() and "x" in capsys.readouterr().err
