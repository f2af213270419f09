"""Depth manifests for any model, the execution providers, and choosing a depth model."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

from service.api.metrics import Metrics
from service.api.resources import load_resources
from service.api.settings import Settings
from service.inference import preprocess
from service.inference.depth import DepthEstimator, PerspectiveEstimator, merge_views
from service.inference.manifest import depth_output, load_manifest
from service.inference.sessions import PROVIDER_ALIASES, provider_names
from service.io import pixels
from service.pipeline.engine import Engine, PipelineOptions
from service.pipeline.panorama_depth import (
    AffinePanorama,
    PerspectiveDepth,
    PerspectiveOptions,
    load_depth_model,
)
from service.synthetic import generate
from tests.conftest import MODELS
from tests.oracle_models import decode_depth, encode_depth, oracle_model


def write(folder: Path, name: str, **changes: object) -> Path:
    """An oracle's manifest with some fields changed (``input.x`` / ``output.x`` for nested
    ones; None removes a field)."""
    path = oracle_model(folder, name)
    data = json.loads(path.read_text())
    for key, value in changes.items():
        where, field = key.split("__") if "__" in key else (None, key)
        target = data if where is None else data[where]
        if value is None:
            target.pop(field, None)
        else:
            target[field] = value
    path.write_text(json.dumps(data))
    return path


def test_the_bundled_manifest_is_one_instance_of_the_depth_manifest():
    manifest = load_manifest(MODELS / "depth.json")
    output = depth_output(manifest)
    assert manifest.projection == "equirectangular" and manifest.input.fixed
    assert (output.kind, output.distance, output.invariance, output.metric) == (
        "depth",
        "ray",
        "scale",
        False,
    )
    assert output.valid_range == (0.1, 50.0) and output.views == 1
    served = manifest.to_json()
    assert served["projection"] == "equirectangular" and served["input"]["width"] == 512


def test_the_bundled_models_path_is_its_session_and_its_manifest_and_nothing_else():
    """Depth of the bundled model, computed here from its ONNX file and its manifest alone
    (another session, the conversion written out): the estimator's, bit for bit."""
    room = generate(21, 300, "indoor").rgb
    estimator = DepthEstimator(load_manifest(MODELS / "depth.json"))
    spec = json.loads((MODELS / "depth.json").read_text())
    session = ort.InferenceSession(str(MODELS / "depth.onnx"), providers=["CPUExecutionProvider"])
    seen = pixels.resize_image(room, (spec["input"]["height"], spec["input"]["width"]))
    x = preprocess.normalise(seen, spec["input"]["mean"], spec["input"]["std"])
    raw = session.run(["depth"], {"image": x})[0][:, 0]
    depth = raw * spec["output"]["scale"]
    low, high = spec["output"]["valid_range"]
    expected = merge_views(np.where((depth >= low) & (depth <= high), depth, 0.0))
    np.testing.assert_array_equal(estimator.predict_model_size(room).depth, expected)


def test_a_dynamic_input_size_follows_its_rule(tmp_path):
    manifest = load_manifest(oracle_model(tmp_path, "size-rule"))
    spec = manifest.input
    assert not spec.fixed and spec.size_for((384, 384)) == (384, 384)
    assert spec.size_for((2048, 4096)) == (512, 1024)  # longest side 1024
    assert spec.size_for((301, 603)) == (300, 602)  # even sides
    rule = type(spec)("x", None, None, (0, 0, 0), (1, 1, 1), multiple_of=14, longest_side=518)
    # 2048 x 1024 shrunk to a longest side of 518 is 518 x 259; multiples of 14: 518 x 252
    assert rule.size_for((1024, 2048)) == (252, 518)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"output__metric": True}, "metric output has invariance 'none'"),
        ({"output__invariance": "shift"}, "invariance"),
        ({"output__distance": "along"}, "distance"),
        ({"output__kind": "normals"}, "output kind"),
        ({"projection": "equirectangular", "input__intrinsics": None}, "along the ray"),
        ({"projection": "fisheye"}, "projection"),
        ({"input__layout": "CHWN"}, "NCHW or NHWC"),
        ({"input__intrinsics": {"name": "fov_deg", "form": "quaternion"}}, "intrinsics"),
        ({"input__height": 64}, "give height and width"),
        ({"task": "upright"}, "needs a fixed size"),
    ],
)
def test_manifests_that_contradict_themselves_are_refused(tmp_path, changes, message):
    path = write(tmp_path, "broken", **changes)
    with pytest.raises(ValueError, match=message):
        manifest = load_manifest(path)
        depth_output(manifest)


def test_an_nhwc_model_gets_its_layout(tmp_path):
    x = preprocess.normalise(np.zeros((2, 4, 6, 3), np.uint8), layout="NHWC")
    assert x.shape == (2, 4, 6, 3)
    assert preprocess.normalise(np.zeros((2, 4, 6, 3), np.uint8)).shape == (2, 3, 4, 6)


def test_the_intrinsics_input_is_the_views_camera(tmp_path):
    estimator = PerspectiveEstimator(load_manifest(oracle_model(tmp_path, "k")))
    feeds = estimator.intrinsics(3, (40, 60), 90.0)
    np.testing.assert_array_equal(feeds["fov_deg"], np.full((3, 1), 90.0, np.float32))
    matrix = write(tmp_path, "matrix", input__intrinsics={"name": "K", "form": "matrix"})
    (k,) = PerspectiveEstimator(load_manifest(matrix)).intrinsics(2, (40, 60), 90.0).values()
    assert k.shape == (2, 3, 3)
    np.testing.assert_allclose(k[0], [[30, 0, 29.5], [0, 30, 19.5], [0, 0, 1]])  # f = 60 / 2


def test_the_metric_oracle_answers_the_planar_depth_of_what_it_sees(tmp_path):
    """The oracle itself, checked by hand: planar depth = distance x cos of the ray."""
    estimator = PerspectiveEstimator(
        load_manifest(oracle_model(tmp_path, "m", affine=False, noise=0.0))
    )
    rng = np.random.default_rng(0)
    view = encode_depth(rng.uniform(0.5, 20.0, (30, 40)))[None]
    raw = estimator.run(view, 60.0)
    f = 20.0 / math.tan(math.radians(30.0))
    rows, cols = np.mgrid[0:30, 0:40]
    cosine = f / np.sqrt(f**2 + (cols - 19.5) ** 2 + (rows - 14.5) ** 2)
    np.testing.assert_allclose(raw.values[0], decode_depth(view[0]) * cosine, rtol=2e-5)


def test_each_manifest_kind_becomes_its_adapter(tmp_path):
    assert isinstance(load_depth_model(load_manifest(MODELS / "depth.json")), DepthEstimator)
    affine = load_manifest(oracle_model(tmp_path, "pano", "equirectangular"))
    assert isinstance(load_depth_model(affine), AffinePanorama)
    perspective = load_depth_model(load_manifest(oracle_model(tmp_path, "persp")))
    assert isinstance(perspective, PerspectiveDepth)
    assert perspective.describe()["views"] == 20
    with pytest.raises(ValueError, match="affine output's shift"):
        DepthEstimator(affine).predict_model_size(np.zeros((32, 64, 3), np.uint8))


def test_the_depth_settings_are_read_from_the_environment(monkeypatch):
    monkeypatch.setenv("UPRIGHT360_PERSPECTIVE_VIEWS", "6")
    monkeypatch.setenv("UPRIGHT360_PERSPECTIVE_FOV_DEG", "100")
    monkeypatch.setenv("UPRIGHT360_DEPTH_MODELS", '["/models/a.json", "b"]')
    monkeypatch.setenv("UPRIGHT360_EXECUTION_PROVIDERS", '["cpu"]')
    settings = Settings()
    assert settings.perspective() == PerspectiveOptions(6, 100.0, 384, 1024, 1)
    assert settings.depth_models == ["/models/a.json", "b"]
    assert provider_names(settings.providers().names) == ("CPUExecutionProvider",)
    monkeypatch.setenv("UPRIGHT360_PERSPECTIVE_VIEWS", "7")
    with pytest.raises(ValueError, match="perspective_views must be one of"):
        Settings()


def test_providers_are_named_as_onnx_runtime_or_by_their_short_names():
    assert provider_names(["cpu"]) == ("CPUExecutionProvider",)
    assert provider_names(["CPUExecutionProvider"]) == ("CPUExecutionProvider",)
    with pytest.raises(ValueError, match="empty"):
        provider_names([])


def absent_provider() -> str:
    """A provider this onnxruntime does not have (CPU builds lack the GPU ones)."""
    for name in PROVIDER_ALIASES.values():
        if name not in ort.get_available_providers():
            return name
    pytest.skip("this onnxruntime has every provider named")


def test_a_provider_the_runtime_lacks_stops_the_start_saying_so():
    missing = absent_provider()
    settings = Settings(models_dir=MODELS, execution_providers=[missing, "cpu"])
    with pytest.raises(RuntimeError, match=f"cannot start.*{missing} is not in this onnxruntime"):
        load_resources(settings, Metrics())


def test_metrics_and_models_say_which_providers_run(app_client):
    text = app_client.get("/metrics").text
    assert 'upright360_execution_provider{provider="CPUExecutionProvider",rank="0"} 1.0' in text
    models = app_client.get("/models").json()
    assert models["execution_providers"] == ["CPUExecutionProvider"]


def test_the_engine_serves_every_depth_model_it_loaded_by_name(tmp_path):
    path = oracle_model(tmp_path, "oracle-metric", affine=False)
    engine = Engine.load(MODELS, depth_models=[str(path)])
    try:
        assert set(engine.depth_models) == {"depth", "oracle-metric"}
        assert engine.default_depth == "depth" and engine.depth is engine.depth_models["depth"]
        room = generate(3, 128, "indoor")
        coded = encode_depth(room.depth)
        options = PipelineOptions(vector=np.array([0, 0, 1.0]), depth_model="oracle-metric")
        result = engine.run_pipeline(coded, options)
        assert result.depth_model == "oracle-metric" and result.scale.source == "model"
        valid = room.depth > 0
        error = np.abs(result.depth[valid] / room.depth[valid] - 1)
        assert np.median(error) < 0.01  # metres as the model gave them
        assert engine.run_pipeline(coded, PipelineOptions(vector=options.vector)).depth_model == (
            "depth"
        )
        with pytest.raises(ValueError, match="depth_model must be one of") as info:
            engine.depth_model("nothing")
        assert info.value.code == "unknown_depth_model"
        listed = engine.manifests()["depth_models"]
        assert listed["oracle-metric"]["projection"] == "perspective"
        assert listed["oracle-metric"]["invariance"] == "none" and listed["oracle-metric"]["metric"]
        assert not listed["oracle-metric"]["default"] and listed["depth"]["default"]
        with pytest.raises(ValueError, match="two depth models are named"):
            Engine.load(MODELS, depth_models=[str(path), str(path)])
    finally:
        engine.close()
