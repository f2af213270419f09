"""The manifest-driven depth wrapper and the rotation-aware pipeline, on real ONNX graphs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from service import synthetic
from service.api.metrics import Metrics
from service.api.resources import load_resources
from service.api.settings import Settings
from service.evaluation.depth_metrics import global_scale, image_metrics
from service.geometry import resample, sphere
from service.inference.depth import DepthEstimator, DepthPrediction, merge_views, view_images
from service.inference.manifest import load_manifest
from service.pipeline.depth import run_pipeline
from tests.conftest import MODELS


def tiny_inverse_depth_model(folder: Path, kind: str, scale: float, hw=(32, 64)) -> Path:
    """An ONNX graph of another input size whose output is 0.25 + 0.1 * mean over channels
    of the normalised input, shaped (N, h, w) (no channel axis), with its manifest."""
    image = helper.make_tensor_value_info("pixels", TensorProto.FLOAT, ["N", 3, *hw])
    out = helper.make_tensor_value_info("inv", TensorProto.FLOAT, ["N", *hw])
    nodes = [
        helper.make_node("ReduceMean", ["pixels", "axes"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "k"], ["mk"]),
        helper.make_node("Add", ["mk", "b"], ["inv"]),
    ]
    inits = [
        helper.make_tensor("axes", TensorProto.INT64, [1], [1]),
        helper.make_tensor("k", TensorProto.FLOAT, [], [0.1]),
        helper.make_tensor("b", TensorProto.FLOAT, [], [0.25]),
    ]
    graph = helper.make_graph(nodes, "tiny", [image], [out], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    onnx.checker.check_model(model)
    path = folder / f"tiny-{kind}.onnx"
    onnx.save(model, path)
    manifest = {
        "name": f"tiny-{kind}",
        "task": "depth",
        "file": path.name,
        "input": {
            "name": "pixels",
            "height": hw[0],
            "width": hw[1],
            "layout": "NCHW",
            "mean": [0.5, 0.5, 0.5],
            "std": [0.5, 0.5, 0.5],
        },
        "output": {
            "name": "inv",
            "kind": kind,
            "metric": False,
            "scale": scale,
            "valid_range": [0.01, 100.0],
        },
    }
    (folder / f"tiny-{kind}.json").write_text(json.dumps(manifest))
    return folder / f"tiny-{kind}.json"


@pytest.mark.parametrize("kind, scale", [("inverse_depth", 1.0), ("disparity", 2.0)])
def test_dropped_in_model_is_read_through_its_manifest(tmp_path, kind, scale):
    estimator = DepthEstimator(load_manifest(tiny_inverse_depth_model(tmp_path, kind, scale)))
    black = np.zeros((128, 256, 3), np.uint8)  # normalised to -1: inv = 0.15
    depth = estimator.predict(black).depth
    assert depth.shape == (128, 256) and depth.dtype == np.float32
    np.testing.assert_allclose(depth, scale / 0.15, rtol=1e-5)
    white = np.full((128, 256), 65535, np.uint16)  # grey 16-bit, normalised to 1: inv = 0.35
    np.testing.assert_allclose(estimator.predict(white).depth, scale / 0.35, rtol=1e-5)
    assert "not metres" in estimator.unit  # its manifest says metric: false


def test_wrong_manifests_are_refused(tmp_path):
    path = tiny_inverse_depth_model(tmp_path, "inverse_depth", 1.0)
    data = json.loads(path.read_text())
    data["output"]["kind"] = "normals"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="output kind"):
        DepthEstimator(load_manifest(path))
    data["output"].update(kind="inverse_depth", views=3)
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="views"):
        DepthEstimator(load_manifest(path))
    data["task"] = "upright"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="task"):
        DepthEstimator(load_manifest(path))
    with pytest.raises(ValueError, match="not found"):
        load_manifest(tmp_path / "missing.json")


@pytest.mark.parametrize("views", [1, 2, 4])
def test_each_view_is_mapped_back_to_the_panorama(views):
    """A 'model' that answers a view's first channel: every view merged back is the input."""
    image = np.random.default_rng(views).integers(1, 256, (16, 32, 3)).astype(np.uint8)
    answers = view_images(image, views)[..., 0].astype(np.float32)
    assert len(answers) == views
    np.testing.assert_allclose(merge_views(answers), image[..., 0], rtol=1e-5)


def test_views_merge_by_geometric_mean_over_the_valid_ones():
    depths = np.stack([np.ones((4, 8)), np.full((4, 8), 4.0)]).astype(np.float32)
    depths[1, 0, 7] = 0.0  # the mirror's column 7 is the image's column 0
    depths[0, 1, 3] = depths[1, 1, 4] = 0.0  # pixel (1, 3) invalid in both views
    merged = merge_views(depths)
    assert merged[0, 0] == pytest.approx(1.0) and merged[1, 3] == 0.0
    assert merged[2, 5] == pytest.approx(2.0) and merged.dtype == np.float32


def test_shipped_depth_turns_with_a_mirrored_or_half_turned_panorama():
    """The shipped model's 4 views (``UPRIGHT360_DEPTH_VIEWS=4``; the manifest serves one)
    make the depth of a mirrored or half-turned panorama that depth mirrored or turned (one
    view alone differs by 2% on average on this room, by up to 19% at a pixel)."""
    estimator = DepthEstimator(load_manifest(MODELS / "depth.json"), views=4)
    assert estimator.views == 4
    image = synthetic.generate(11, estimator.input_hw[0], "indoor").rgb  # no resize at the seam
    depth = estimator.predict_model_size(image).depth
    mirrored = estimator.predict_model_size(np.ascontiguousarray(image[:, ::-1])).depth
    turned = estimator.predict_model_size(np.roll(image, image.shape[1] // 2, axis=1)).depth
    np.testing.assert_allclose(mirrored[:, ::-1], depth, rtol=1e-4)
    np.testing.assert_allclose(np.roll(turned, -depth.shape[1] // 2, axis=1), depth, rtol=1e-4)


def test_the_depth_views_setting_overrides_the_manifest():
    resources = load_resources(Settings(models_dir=MODELS, depth_views=4), Metrics())
    try:
        assert resources.engine.depth is not None and resources.engine.depth.views == 4
        assert resources.engine.manifests()["depth"]["output"]["views"] == 4  # as served
        assert resources.engine.depth.manifest.output["views"] == 1  # the file's, untouched
    finally:
        resources.close()
    with pytest.raises(RuntimeError, match="depth views must be one of"):
        load_resources(Settings(models_dir=MODELS, depth_views=3), Metrics())


class OracleDepth:
    """A depth 'model' that knows the scene: for the pipeline's plumbing, not for accuracy.

    It returns the exact depth of whatever aligned view it is given (the scene's depth,
    rotated by the rotation the pipeline applied), at a model size of 128 x 256.
    """

    metric = True  # exact metres

    def __init__(self, depth_upright: np.ndarray) -> None:
        self.depth_upright = depth_upright
        self.view_rotation = np.eye(3)

    def predict_model_size(
        self, image: np.ndarray, pool: object = None, up: object = None
    ) -> DepthPrediction:
        return DepthPrediction(
            resample.rotate_depth(self.depth_upright, self.view_rotation, (128, 256)), 0.0
        )


def step_scene(height: int = 256) -> np.ndarray:
    """Background 6 m, a near box-like patch 2 m: one sharp depth step."""
    d = sphere.equirect_directions(height, 2 * height)
    depth = np.full(d.shape[:2], 6.0, np.float32)
    depth[(np.abs(d[..., 1]) < 0.3) & (d[..., 0] > 0.6) & (np.abs(d[..., 2]) < 0.4)] = 2.0
    return depth


def test_pipeline_derotated_depth_has_no_value_between_the_two_sides():
    depth_up = step_scene()
    v = sphere.pitch_roll_to_vector(35.0, -50.0)
    tilted_depth = resample.rotate_depth(depth_up, sphere.align_rotation(v).T)
    image = np.zeros((*depth_up.shape, 3), np.uint8)
    oracle = OracleDepth(depth_up)  # the aligned view of the tilted scene is the upright one
    result = run_pipeline(image, v, oracle, threshold_deg=14)
    assert result.applied and result.derotated
    values = result.depth[result.depth > 0]
    between = (values > 2.0 + 1e-4) & (values < 6.0 - 1e-4)
    assert not between.any()
    # and it lands where the tilted scene's step is: most pixels agree exactly
    assert np.mean(np.isclose(result.depth, tilted_depth)) > 0.97


def test_pipeline_threshold_and_keep_aligned_options():
    depth_up = step_scene(128)
    image = np.zeros((128, 256, 3), np.uint8)
    oracle = OracleDepth(depth_up)
    small_tilt = sphere.pitch_roll_to_vector(5.0, 3.0)
    result = run_pipeline(image, small_tilt, oracle, threshold_deg=14)
    assert not result.applied and result.aligned_image is image
    np.testing.assert_allclose(result.tilt_deg, sphere.tilt_deg(small_tilt))
    big = sphere.pitch_roll_to_vector(40.0, 0.0)
    kept = run_pipeline(image, big, oracle, threshold_deg=14, derotate=False)
    assert kept.applied and not kept.derotated
    # kept in the aligned frame: the aligned view of this tilted scene is the upright scene
    assert np.mean(np.isclose(kept.depth, depth_up)) > 0.99
    derotated = run_pipeline(image, big, oracle, threshold_deg=14)
    tilted = resample.rotate_depth(depth_up, sphere.align_rotation(big).T)  # the input's own frame
    assert np.mean(np.isclose(derotated.depth, tilted)) > 0.97
    near_kept, near_derotated = kept.depth == 2.0, derotated.depth == 2.0
    assert np.sum(near_kept & near_derotated) < 0.5 * np.sum(near_kept)  # the step moved
    np.testing.assert_array_equal(derotated.aligned_depth, kept.depth)
    with pytest.raises(ValueError, match="upright"):
        run_pipeline(image, None, oracle)


def test_metrics_by_hand():
    gt = np.array([[1.0, 2.0, 4.0, 0.0]], np.float32)
    pred = np.array([[2.0, 4.0, 8.0, 5.0]], np.float32)  # exactly 2x: median scaling fixes it
    m = image_metrics(pred, gt)
    assert m["abs_rel"] == pytest.approx(0.0, abs=1e-12) and m["delta1"] == 1.0
    m = image_metrics(pred, gt, median_scaling=False)
    assert m["abs_rel"] == pytest.approx(1.0)
    assert m["rms_log"] == pytest.approx(math.log(2.0))
    assert m["delta3"] == 0.0
    assert m["abs_rel_unscaled"] == pytest.approx(1.0)
    # one image 2x too far, one 4x: the factor that best puts both in metres is 1/sqrt(8)
    preds = np.stack([pred, 2 * pred])
    assert global_scale(preds, np.stack([gt, gt])) == pytest.approx(1 / math.sqrt(8))


def test_abs_rel_over_the_sphere_weights_a_polar_cap_by_its_solid_angle():
    # 10% too far above latitude 60 degrees, exact elsewhere (the median is untouched): per
    # pixel the cap is 30/180 of the rows; on the sphere it is (1 - sin 60) / 2 of the area
    gt = np.full((180, 360), 3.0, np.float32)
    pred = gt.copy()
    pred[:30] *= 1.1
    m = image_metrics(pred, gt)
    assert m["abs_rel"] == pytest.approx(0.1 * 30 / 180, rel=1e-3)
    cap = (1 - math.sin(math.radians(60))) / 2
    assert m["abs_rel_sphere"] == pytest.approx(0.1 * cap, rel=1e-3)
