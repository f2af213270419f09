"""Depth weights recovered from an exported ONNX file (batch norms folded by the export):
the rebuilt network computes what the file computes, trains with its batch norms frozen, and
a file of another network is refused; ``train-depth --init-onnx`` exports it back unchanged
(training extra)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from training import batch_norm  # noqa: E402
from training.depth_model import DepthNet  # noqa: E402
from training.export import export_onnx  # noqa: E402
from training.onnx_weights import load_folded  # noqa: E402

HW = (64, 128)


def trained_looking(width: int = 32, seed: int = 0) -> DepthNet:
    """A DepthNet whose batch norms that train have statistics and affine parameters far from
    their defaults (as after training), so that folding them changes every convolution."""
    generator = torch.Generator().manual_seed(seed)
    model = DepthNet(width=width)
    model.train()
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d) and m.training:
                n = m.num_features
                m.running_mean.copy_(torch.randn(n, generator=generator) * 0.5)
                m.running_var.copy_(torch.rand(n, generator=generator) * 2 + 0.2)
                m.weight.copy_(torch.randn(n, generator=generator) * 0.5 + 1.0)
                m.bias.copy_(torch.randn(n, generator=generator) * 0.2)
    model.eval()
    return model


def exported(tmp_path: Path, model: DepthNet) -> Path:
    path = tmp_path / "depth.onnx"
    export_onnx(model, path, HW, "depth")
    return path


def log_depth_of_file(path: Path, x: torch.Tensor) -> np.ndarray:
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return np.log(session.run(None, {"image": x.numpy()})[0])


def log_depth_of_model(model: DepthNet, x: torch.Tensor) -> np.ndarray:
    model.eval()
    with torch.no_grad():
        return model.log_depth(x).numpy()


def test_the_rebuilt_network_computes_what_the_file_computes(tmp_path):
    path = exported(tmp_path, trained_looking())
    fresh = DepthNet()
    convs = {n: m for n, m in fresh.named_modules() if isinstance(m, torch.nn.Conv2d)}
    norms = {n: m.weight.flatten(1).norm(dim=1).clone() for n, m in convs.items()}
    # every convolution but the decoder's two 1x1 ones has a batch norm
    assert load_folded(fresh, path, torch.zeros(1, 3, *HW)) == 57
    x = torch.randn(2, 3, *HW, generator=torch.Generator().manual_seed(2))
    np.testing.assert_allclose(log_depth_of_model(fresh, x), log_depth_of_file(path, x), atol=1e-4)
    # the folded convolutions keep the weight scale of the model the recipe trains from
    for name, conv in convs.items():
        if name not in ("reduce", "head"):  # the two without a batch norm: the file's weights
            torch.testing.assert_close(conv.weight.flatten(1).norm(dim=1), norms[name])


def test_with_frozen_norms_the_imported_network_trains_without_losing_its_statistics(tmp_path):
    """Training-mode passes leave the imported statistics alone (nothing for the batch-norm
    re-estimation to do), so before a step the network is still the file's; a step changes it."""
    path = exported(tmp_path, trained_looking())
    model = DepthNet(frozen_norms=True)
    load_folded(model, path, torch.zeros(1, 3, *HW))
    x = torch.randn(2, 3, *HW, generator=torch.Generator().manual_seed(3))
    model.train()
    model.log_depth(x * 3.0 + 1.0)  # a batch unlike any other: it would move running statistics
    assert batch_norm.reestimate(model, [x]) == 0
    expected = log_depth_of_file(path, x)
    np.testing.assert_allclose(log_depth_of_model(model, x), expected, atol=1e-4)
    model.train()
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    model.log_depth(x).mean().backward()
    optimizer.step()
    assert np.abs(log_depth_of_model(model, x) - expected).max() > 1e-3


def test_a_file_of_another_network_is_refused(tmp_path):
    path = exported(tmp_path, trained_looking(width=16))
    with pytest.raises(ValueError, match="shape"):
        load_folded(DepthNet(width=32), path, torch.zeros(1, 3, *HW))


def test_train_depth_from_an_exported_model_needs_frozen_norms(tmp_path, capsys):
    from service.cli.main import main

    path = exported(tmp_path, trained_looking())
    args = ["train-depth", "--workdir", str(tmp_path / "work"), "--height", "64"]
    args += ["--scenes", "2", "--val-scenes", "2", "--batch-size", "2", "--max-samples", "0"]
    assert main([*args, "--init-onnx", str(path)]) != 0
    assert "--frozen-norms" in capsys.readouterr().err


@pytest.mark.slow
def test_train_depth_from_an_exported_model_exports_it_back(tmp_path):
    """``--init-onnx FILE --frozen-norms --max-samples 0``: the checkpoint written at 0 samples
    and its export compute what FILE computes (the base of ``average-checkpoints``)."""
    from service.cli.main import main

    path = exported(tmp_path, trained_looking())
    work, out = tmp_path / "work", tmp_path / "out" / "depth.onnx"
    args = ["train-depth", "--workdir", str(work), "--height", "64", "--scenes", "2"]
    args += ["--val-scenes", "2", "--batch-size", "2", "--max-samples", "0", "--threads", "1"]
    args += ["--init-onnx", str(path), "--frozen-norms", "--export-checkpoint", "last"]
    assert main([*args, "--export", str(out)]) == 0
    assert (work / "last.pt").is_file()
    x = torch.randn(2, 3, *HW, generator=torch.Generator().manual_seed(4))
    np.testing.assert_allclose(log_depth_of_file(out, x), log_depth_of_file(path, x), atol=1e-4)
    # validated never: strict JSON, no Infinity for the best figure
    training = json.loads(out.with_suffix(".json").read_text(), parse_constant=refuse)["training"]
    assert training["best_val_abs_rel"] is None and training["samples"] == 0


def refuse(constant: str) -> None:
    """``json.loads`` hook: fail on NaN / Infinity, which JSON does not have."""
    raise ValueError(f"not JSON: {constant}")
