"""The exported ONNX graphs compute what the torch models compute, and the wrapper reads them."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from service.geometry import sphere
from service.inference import preprocess
from service.inference.manifest import load_manifest
from service.inference.upright import UprightEstimator
from training.export import export_upright
from training.upright_model import UprightNet


@pytest.mark.parametrize("kind", ["vector", "angles"])
def test_onnx_runtime_agrees_with_torch(tmp_path, kind):
    torch.manual_seed(0)
    hw = (64, 128)
    model = UprightNet(kind, input_hw=hw).eval()
    path = tmp_path / f"upright-{kind}.onnx"
    export_upright(model, path, hw, {"samples": 0, "best": 0.0})
    estimator = UprightEstimator(load_manifest(path.with_suffix(".json")))
    rng = np.random.default_rng(1)
    images = rng.integers(0, 256, (3, *hw, 3), dtype=np.uint8)
    with torch.no_grad():
        expected = model(torch.from_numpy(preprocess.normalise(images))).numpy()
    if kind == "angles":
        from service.inference.upright import polar_azimuth_to_vector

        expected = polar_azimuth_to_vector(expected.astype(np.float64))
    got = estimator.predict(images)  # also checks the dynamic batch (3)
    errors = sphere.angular_error_deg(
        got, expected / np.linalg.norm(expected, axis=1, keepdims=True)
    )
    assert np.max(errors) < 1e-3


def test_vector_model_output_is_unit_and_loss_is_two_minus_two_cos():
    from training.upright_model import vector_loss

    model = UprightNet("vector", input_hw=(64, 128)).eval()
    with torch.no_grad():
        out = model(torch.zeros(2, 3, 64, 128))
    np.testing.assert_allclose(out.norm(dim=1).numpy(), 1.0, atol=1e-6)
    a = torch.tensor([[0.0, 0.0, 1.0]])
    b = torch.tensor([[np.sin(0.3), 0.0, np.cos(0.3)]], dtype=torch.float32)
    assert float(vector_loss(a, b)) == pytest.approx(2 * (1 - np.cos(0.3)), rel=1e-5)


def test_frozen_blocks_do_not_train():
    model = UprightNet("vector", frozen_blocks=5)
    frozen = [p for p in model.encoder.stem.parameters()] + [
        p for b in model.encoder.blocks[:5] for p in b.parameters()
    ]
    assert frozen and not any(p.requires_grad for p in frozen)
    assert all(p.requires_grad for p in model.encoder.blocks[5].parameters())
    model.train()
    assert not model.encoder.stem.training and model.encoder.blocks[5].training


def test_spherical_head_turns_with_a_yaw_of_its_features():
    from training.upright_model import SphericalHead

    torch.manual_seed(2)
    head = SphericalHead(8, (6, 12)).eval()
    features = torch.randn(1, 8, 6, 12)
    with torch.no_grad():
        out = head(features)[0].numpy()
        shifted = head(torch.roll(features, 2, dims=3))[0].numpy()
    np.testing.assert_allclose(shifted, sphere.column_shift_rotation(2, 12) @ out, atol=1e-5)
    # the weights see direction: the same features in other rows give another vector
    with torch.no_grad():
        flipped = head(torch.flip(features, dims=[2]))[0].numpy()
    assert np.abs(flipped - out).max() > 1e-3


def test_cell_vectors_sum_to_the_head_output_and_their_loss_sees_every_cell():
    from training.upright_model import SphericalHead, cell_vector_loss

    torch.manual_seed(3)
    head = SphericalHead(4, (4, 8)).eval()
    features = torch.randn(2, 4, 4, 8)
    with torch.no_grad():
        cells = head.cells(features)
        torch.testing.assert_close(cells.sum(dim=(2, 3)), head(features))
    up = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    # every cell pointing up (at any positive length): zero loss
    aligned = up[:, :, None, None] * torch.rand(2, 1, 4, 8).add(0.1)
    assert float(cell_vector_loss(aligned, up)) == pytest.approx(0.0, abs=1e-6)
    # one cell of 64 pointing sideways adds 2(1 - cos 90 deg) / 64
    one_off = aligned.clone()
    one_off[0, :, 1, 2] = torch.tensor([1.0, 0.0, 0.0])
    assert float(cell_vector_loss(one_off, up)) == pytest.approx(2.0 / 64, rel=1e-5)


def test_depth_export_says_metric_only_within_the_scale_rule(tmp_path):
    """The exported depth model agrees with torch times the manifest's scale, and its manifest
    says ``metric: true`` only when the unscaled validation Abs Rel is within
    METRIC_SCALE_RATIO of the scaled one."""
    from service.evaluation.depth_metrics import METRIC_SCALE_RATIO
    from service.inference.depth import DepthEstimator
    from training.depth_model import DepthNet
    from training.export import export_depth

    torch.manual_seed(0)
    hw = (64, 128)
    model = DepthNet().eval()
    state = {"samples": 0, "best": 0.1, "history": []}
    flags = {}
    for name, unscaled in (("near", 0.99 * METRIC_SCALE_RATIO), ("far", 1.01 * METRIC_SCALE_RATIO)):
        path = tmp_path / name / "depth.onnx"
        metrics = {"abs_rel": 0.1, "abs_rel_unscaled": 0.1 * unscaled}
        export_depth(model, path, hw, state, metrics, scale=2.0)
        estimator = DepthEstimator(load_manifest(path.with_suffix(".json")))
        flags[name] = estimator.manifest.output["metric"]
    assert flags == {"near": True, "far": False}
    image = np.random.default_rng(2).integers(0, 256, (*hw, 3), dtype=np.uint8)
    with torch.no_grad():
        expected = model(torch.from_numpy(preprocess.normalise(image[None])))[0, 0].numpy()
    got = estimator.predict_model_size(image).depth  # the manifest's scale applied
    assert np.allclose(got, 2.0 * expected, rtol=1e-3)
