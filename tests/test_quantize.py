"""The int8 upright model: the shipped one follows the float model, and the command makes one."""

from __future__ import annotations

import shutil
from types import SimpleNamespace

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import numpy_helper

from service.evaluation import poses
from service.geometry import sphere
from service.inference import preprocess
from service.inference.manifest import DEFAULT_MODELS_DIR, load_manifest
from service.inference.upright import UprightEstimator
from service.io import pixels
from service.synthetic import generate


def tilted_scenes(count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(tilted synthetic panorama at 256x512, its up vector), poses up to 60 degrees."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        v = sphere.pitch_roll_to_vector(*rng.uniform(-40, 40, 2))
        scene = generate(seed + i, height=256, kind="indoor" if i % 3 else "outdoor").rgb
        out.append((poses.tilt(scene, v), v))
    return out


def fused_vs_qdq_deg(scenes: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Per scene, the angle between the shipped int8 model's answers with ONNX Runtime's fused
    int8 kernels (optimisations on) and with the graph's float QDQ semantics (off)."""
    manifest = load_manifest(DEFAULT_MODELS_DIR / "upright-int8.json")
    spec = manifest.input
    batch = np.concatenate(
        [
            preprocess.normalise(
                pixels.resize_image(image, (spec.height, spec.width)), spec.mean, spec.std
            )
            for image, _ in scenes
        ]
    )
    answers = []
    for level in (
        ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
        ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
    ):
        options = ort.SessionOptions()
        options.graph_optimization_level = level
        session = ort.InferenceSession(
            str(manifest.path), options, providers=["CPUExecutionProvider"]
        )
        answers.append(session.run(None, {spec.name: batch})[0])
    return np.asarray(sphere.angular_error_deg(*answers))


def float_vs_int8(scenes: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Per scene, the angle between the float and the int8 model's estimates, and (N, 2) their
    errors against the truth (float, int8)."""
    float_model = UprightEstimator.from_models_dir(DEFAULT_MODELS_DIR, "upright", 1)
    int8_model = UprightEstimator.from_models_dir(DEFAULT_MODELS_DIR, "upright-int8", 1)
    gaps, errors = [], []
    for image, v in scenes:
        a = float_model.estimate(image).vector
        b = int8_model.estimate(image).vector
        gaps.append(sphere.angular_error_deg(a, b))
        errors.append((sphere.angular_error_deg(a, v), sphere.angular_error_deg(b, v)))
    return np.array(gaps), np.array(errors)


def test_shipped_int8_model_gives_the_same_answers_on_every_x86_cpu():
    """Its int8 weights use 7 bits (``reduce_range``): a pair of uint8 x int8 products then sums
    to at most 2 * 255 * 64 = 32640, so the int16 sums of AVX2 / AVX-512 without VNNI cannot
    saturate and the fused int8 kernels compute the exact integer result on every x86 CPU. So
    they agree, within rounding, with the graph's float QDQ semantics (graph optimisations off:
    no int8 kernels, the same on every CPU). Measured on 12 scenes (``python -m
    bench.int8_agreement``): median 0.31, max 1.52 deg;
    the previous 8-bit copy, on an AVX2 CPU without VNNI: median 1.29, max 5.67 deg."""
    path = DEFAULT_MODELS_DIR / "upright-int8.onnx"
    weights = [
        numpy_helper.to_array(t)
        for t in onnx.load(str(path)).graph.initializer
        if t.data_type == onnx.TensorProto.INT8
    ]
    assert weights and max(int(np.abs(w.astype(np.int16)).max()) for w in weights) <= 64
    gaps = fused_vs_qdq_deg(tilted_scenes(12, 4_100_000))
    assert np.median(gaps) < 0.6 and gaps.max() < 3.0, gaps


def test_shipped_int8_model_follows_the_float_model():
    """Measured (the same on every x86 CPU, see above): median gap 1.10, max 3.98 deg; median
    error 4.04 deg float, 4.25 deg int8."""
    manifest = load_manifest(DEFAULT_MODELS_DIR / "upright-int8.json")
    source = load_manifest(DEFAULT_MODELS_DIR / "upright.json")
    assert manifest.name == "vectorup-int8"
    assert manifest.extra["quantization"]["from"] == "upright.onnx"
    assert manifest.input == source.input and manifest.output == source.output
    gaps_arr, errors_arr = float_vs_int8(tilted_scenes(12, 4_100_000))
    assert np.median(gaps_arr) < 1.5 and gaps_arr.max() < 5.0, gaps_arr
    # as accurate as the float model on scenes neither saw (both well under a random 90 deg)
    assert np.median(errors_arr[:, 1]) < np.median(errors_arr[:, 0]) + 1.5, errors_arr


@pytest.mark.slow
def test_quantize_command_writes_a_working_int8_model(tmp_path):
    from training.quantize import run

    for name in ("upright.json", "upright.onnx"):
        shutil.copy(DEFAULT_MODELS_DIR / name, tmp_path / name)
    args = SimpleNamespace(
        data=[],
        models=str(tmp_path),
        source="upright",
        target="small-int8",
        real_poses=0,
        synthetic=8,
        method="minmax",
        workdir=str(tmp_path / "calibration"),
    )
    assert run(args) == 0
    manifest = load_manifest(tmp_path / "small-int8.json")
    assert manifest.path == tmp_path / "small-int8.onnx"
    assert manifest.extra["quantization"]["calibration"] == "minmax, 8 tilted samples"
    assert manifest.path.stat().st_size < 0.5 * (tmp_path / "upright.onnx").stat().st_size
    float_model = UprightEstimator.from_models_dir(tmp_path, "upright", 1)
    int8_model = UprightEstimator.from_models_dir(tmp_path, "small-int8", 1)
    gaps = [
        sphere.angular_error_deg(float_model.estimate(im).vector, int8_model.estimate(im).vector)
        for im, _ in tilted_scenes(4, 4_200_000)
    ]
    assert np.median(gaps) < 5.0, gaps
