"""Perspective and panorama depth models behind the gravity alignment, exactly: oracle ONNX
graphs that read the true distance from a depth-coded room (``tests/oracle_models.py``)
must come back through the adapters, /pipeline, /depth, the CLI and the batch engine with the
room's true depth, up to one scale per panorama (affine oracles) or as it is (metric)."""

from __future__ import annotations

import base64
import io
import json
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from service.cli.main import main
from service.evaluation.depth_metrics import image_metrics
from service.geometry import resample, sphere
from service.inference.manifest import load_manifest
from service.io import codecs
from service.pipeline.panorama_depth import PerspectiveOptions, load_depth_model
from service.synthetic import generate
from tests.conftest import running_server
from tests.oracle_models import encode_depth, oracle_model

ORACLES = {
    "oracle-perspective-affine": ("perspective", True),
    "oracle-perspective-metric": ("perspective", False),
    "oracle-panorama-affine": ("equirectangular", True),
}


@pytest.fixture(scope="module")
def oracles(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("oracles")
    return {name: oracle_model(folder, name, *kind) for name, kind in ORACLES.items()}


def tilted_room(seed: int, v: np.ndarray, height: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic room seen with up vector ``v``: its depth-coded image and true depth."""
    scene = generate(seed, height, "indoor")
    truth = resample.rotate_depth(scene.depth, sphere.align_rotation(v).T)
    return encode_depth(truth), truth


def test_the_perspective_adapter_gives_back_the_rooms_depth_up_to_one_scale(oracles):
    """Views with scales of 0.5-2 and shifts of 20% of their own, 1% noise: one depth."""
    options = PerspectiveOptions(output_height=256)
    model = load_depth_model(load_manifest(oracles["oracle-perspective-affine"]), 1, None, options)
    coded, truth = tilted_room(4_000_100, np.array([0.0, 0.0, 1.0]))
    prediction = model.predict(coded)
    assert prediction.alignment.shift_source == "floor"
    assert len(set(np.round(prediction.alignment.scales, 3))) == 20  # each view its own
    assert image_metrics(prediction.depth, truth)["abs_rel"] < 0.01


def test_the_panorama_adapter_finds_the_shift_from_the_floor(oracles):
    model = load_depth_model(load_manifest(oracles["oracle-panorama-affine"]))
    coded, truth = tilted_room(4_000_101, np.array([0.0, 0.0, 1.0]))
    prediction = model.predict(coded)
    assert prediction.alignment.shift_source == "floor"
    assert image_metrics(prediction.depth, truth)["abs_rel"] < 0.0125
    # the same panorama turned upside down has its floor above: the world's up says where
    flipped = resample.rotate(coded, np.diag([1.0, -1.0, -1.0]))
    down = model.predict_model_size(flipped, up=np.array([0.0, 0.0, -1.0]))
    assert down.alignment.shift_source == "floor"


@pytest.fixture(scope="module")
def oracle_server(oracles) -> Iterator[str]:
    env = {
        "UPRIGHT360_DEPTH_MODELS": json.dumps([str(p) for p in oracles.values()]),
        "UPRIGHT360_PERSPECTIVE_DEPTH_HEIGHT": "512",
        "UPRIGHT360_EXR_MANTISSA_BITS": "23",
    }
    with running_server(env, timeout_s=180) as url:
        yield url


def pipeline(url: str, image: np.ndarray, **params: object) -> tuple[dict, np.ndarray]:
    png = codecs.encode_image(image, ".png")
    response = httpx.post(
        f"{url}/pipeline", files={"image": ("room.png", png)}, params=params, timeout=120
    )
    answer = response.raise_for_status().json()
    return answer, codecs.decode_depth_exr(base64.b64decode(answer["depth"]["data"]))


@pytest.mark.slow
@pytest.mark.parametrize("pitch, roll", [(18.0, -9.0), (4.0, 6.0)])  # rotated; left as it is
def test_pipeline_with_a_known_up_vector_gives_back_the_true_depth(oracle_server, pitch, roll):
    v = sphere.pitch_roll_to_vector(pitch, roll)
    coded, truth = tilted_room(4_000_102, v)
    upright = ",".join(f"{x:.9f}" for x in v)
    for name, bound, scaled in (
        ("oracle-perspective-affine", 0.01, True),
        ("oracle-perspective-metric", 0.01, False),
        ("oracle-panorama-affine", 0.0125, True),
    ):
        answer, depth = pipeline(oracle_server, coded, upright=upright, depth_model=name)
        assert answer["depth_model"] == name and answer["applied"] == (pitch > 14)
        metrics = image_metrics(depth, truth, median_scaling=scaled)
        assert metrics["abs_rel"] < bound, name
        alignment = answer["depth_alignment"]
        assert alignment["views"] == (1 if "panorama" in name else 20)
        assert alignment["shift_source"] == ("none" if "metric" in name else "floor")
    # the bundled model answers by default, without an alignment
    answer, _ = pipeline(oracle_server, coded, upright=upright)
    assert answer["depth_model"] == "depth" and answer["depth_alignment"] is None


@pytest.mark.slow
def test_models_lists_each_depth_model_and_depth_answers_with_any(oracle_server, oracles):
    models = httpx.get(f"{oracle_server}/models", timeout=30).json()["depth_models"]
    assert set(models) == {"depth", *ORACLES}
    for name, (projection, affine) in ORACLES.items():
        assert models[name]["projection"] == projection
        assert models[name]["invariance"] == ("affine" if affine else "none")
        assert models[name]["kind"] == ("inverse_depth" if affine else "depth")
        assert models[name]["file_bytes"] == oracles[name].with_suffix(".onnx").stat().st_size
    assert models["oracle-perspective-affine"]["views"] == 20
    coded, truth = tilted_room(4_000_103, sphere.UP)
    png = codecs.encode_image(coded, ".png")
    response = httpx.post(
        f"{oracle_server}/depth",
        files={"image": ("room.png", png)},
        params={"format": "npy", "depth_model": "oracle-perspective-metric"},
        timeout=120,
    )
    assert response.headers["X-Depth-Model"] == "oracle-perspective-metric"
    assert response.headers["X-Depth-Unit"].startswith("metres")
    depth = np.load(io.BytesIO(response.content))
    assert image_metrics(depth, truth, median_scaling=False)["abs_rel"] < 0.01
    metrics = httpx.get(f"{oracle_server}/metrics", timeout=30).text
    assert 'upright360_inference_seconds_count{model="oracle-perspective-metric"}' in metrics


@pytest.mark.parametrize("path", ["/depth", "/pipeline"])
def test_an_unknown_depth_model_is_a_clear_422(app_client, path):
    png = codecs.encode_image(np.zeros((32, 64, 3), np.uint8), ".png")
    response = app_client.post(
        path, files={"image": ("a.png", png)}, params={"depth_model": "no-such-model"}
    )
    assert response.status_code == 422
    error = response.json()["error"]
    assert error["code"] == "unknown_depth_model" and "'depth'" in error["message"]


@pytest.mark.slow
def test_the_cli_and_the_batch_engine_take_the_depth_model(oracles, tmp_path, monkeypatch):
    monkeypatch.setenv("UPRIGHT360_DEPTH_MODELS", json.dumps([str(p) for p in oracles.values()]))
    monkeypatch.setenv("UPRIGHT360_PERSPECTIVE_DEPTH_HEIGHT", "256")
    v = sphere.pitch_roll_to_vector(20.0, 5.0)
    coded, truth = tilted_room(4_000_104, v)
    src = tmp_path / "in"
    src.mkdir()
    codecs.write_image(src / "room.png", coded)
    upright = ",".join(f"{x:.9f}" for x in v)
    name = "oracle-perspective-metric"
    out = tmp_path / "cli"
    args = ["pipeline", str(src / "room.png"), "--out", str(out), "--upright", upright]
    assert main([*args, "--depth-model", name]) == 0
    answer = json.loads((out / "room.json").read_text())
    assert answer["depth_model"] == name and answer["scale_source"] == "model"
    depth = codecs.read_depth_exr(out / "room.depth.exr")
    assert image_metrics(depth, truth, median_scaling=False)["abs_rel"] < 0.01
    assert main([*args, "--depth-model", "no-such-model"]) == 1  # reported, not a crash
    dst = tmp_path / "batch"
    assert main(["batch", str(src), str(dst), "--depth-model", name, "--no-refine"]) == 0
    row = json.loads((dst / "room.json").read_text())
    assert row["depth_model"] == name
    record = json.loads((dst / "manifest.json").read_text())
    assert record["models"]["depth"]["name"] == name and record["options"]["depth_model"] == name
