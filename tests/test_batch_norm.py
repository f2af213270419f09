"""Batch-norm statistics re-estimated from batches: the average of the batches' own
statistics, frozen batch norms untouched (training extra)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from training.batch_norm import reestimate  # noqa: E402


class PartlyFrozen(torch.nn.Module):
    """Two batch norms in a row, the first kept in eval mode while training (as
    ``LiteEncoder`` keeps its frozen blocks)."""

    def __init__(self) -> None:
        super().__init__()
        self.frozen = torch.nn.BatchNorm2d(2)
        self.trained = torch.nn.BatchNorm2d(2)

    def train(self, mode: bool = True) -> PartlyFrozen:
        super().train(mode)
        self.frozen.eval()
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.trained(self.frozen(x))


def test_running_statistics_become_the_average_of_the_batches():
    torch.manual_seed(0)
    model = PartlyFrozen()
    frozen_mean = torch.tensor([0.5, -0.5])
    model.frozen.running_mean.copy_(frozen_mean)
    model.trained.running_mean.fill_(7.0)  # what the last training batches left behind
    batches = [torch.randn(4, 2, 3, 3) * scale + shift for scale, shift in ((1, 2), (3, -1))]
    assert reestimate(model, batches) == 1
    # the frozen norm passes x through its fixed statistics; the trained one sees that output
    seen = [model.frozen(x) for x in batches]
    mean = torch.stack([x.mean(dim=(0, 2, 3)) for x in seen]).mean(dim=0)
    var = torch.stack([x.var(dim=(0, 2, 3), unbiased=True) for x in seen]).mean(dim=0)
    torch.testing.assert_close(model.trained.running_mean, mean)
    torch.testing.assert_close(model.trained.running_var, var)
    torch.testing.assert_close(model.frozen.running_mean, frozen_mean)
    assert not model.training and model.trained.momentum == 0.1


@pytest.mark.slow
def test_train_depth_validates_and_exports_with_reestimated_statistics(tmp_path):
    """One tiny train-depth run: the saved checkpoint carries statistics from the 3 batches of
    ``--bn-samples 48`` (a reset counter that counted them), not from the 1 training step."""
    from service.cli.main import main

    work = tmp_path / "work"
    args = ["train-depth", "--workdir", str(work), "--height", "64", "--scenes", "16"]
    args += ["--val-scenes", "2", "--batch-size", "2", "--epoch-samples", "2"]
    args += ["--max-samples", "2", "--bn-samples", "48", "--threads", "1"]
    assert main([*args, "--export", str(tmp_path / "depth.onnx")]) == 0
    state = torch.load(work / "best.pt", map_location="cpu", weights_only=False)["model"]
    decoder = state["up2.conv2.norm.num_batches_tracked"]
    assert int(decoder) == 3
    assert (tmp_path / "depth.onnx").is_file() and (tmp_path / "depth.json").is_file()
