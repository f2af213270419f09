"""``upright360 quantize-upright``: an int8 copy of the upright model for fast CPU inference.

Static quantisation with ONNX Runtime (QDQ format): weights int8 per output channel in 7 bits
(``reduce_range``: a pair of uint8 x int8 products sums to at most 2 * 255 * 64, so the int16
sums of AVX2 and AVX-512 without VNNI cannot saturate, and every x86 CPU computes the same
integers), activations uint8 with ranges calibrated on tilted panoramas exactly like the
training samples (``training.upright_data``: real panoramas of the *training* split, never the
validation split, and synthetic scenes, tilted to a Fibonacci lattice of poses at full
resolution, then area-downscaled) and normalised by the service's own preprocessing. The
manifest is the source model's with a new name, file and a ``quantization`` block; the input
and output are unchanged. The first convolution (it sees the normalised pixels) and the
regression layer stay float32, which keeps the int8 answers closer to the float model's at no
cost in speed. CPUs with int8 dot-product instructions (AVX-512 VNNI, AMX) run it much faster
(``bench/bench_upright.py``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import onnx
from onnxruntime.quantization import (
    CalibrationDataReader,
    CalibrationMethod,
    QuantFormat,
    QuantType,
    quant_pre_process,
    quantize_static,
)

from service.evaluation import poses
from service.evaluation.datasets import real_panoramas, split_real
from service.inference import preprocess
from service.inference.manifest import DEFAULT_MODELS_DIR, load_manifest, write_manifest
from training.upright_data import build_pose_cache, real_sources, synthetic_sources

CALIBRATION_SEED = 777  # a lattice of its own, not the training or evaluation poses
# first synthetic seed (upright training from 1e6, depth training 2e6, eval-depth 4e6)
CALIBRATION_SCENES = 6_000_000


class _Batches(CalibrationDataReader):
    """Feeds normalised NCHW float32 batches to ONNX Runtime's calibrator."""

    def __init__(self, batches: list[np.ndarray], input_name: str) -> None:
        self._batches = iter(batches)
        self._input_name = input_name

    def get_next(self) -> dict[str, np.ndarray] | None:
        batch = next(self._batches, None)
        return None if batch is None else {self._input_name: batch}


def calibration_images(
    data: list[str], real_poses: int, synthetic: int, hw: tuple[int, int], workdir: Path
) -> np.ndarray:
    """(N, H, W, 3) uint8 tilted samples: ``real_poses`` per training-split panorama of the
    ``data`` folders (if any) and one per synthetic scene."""
    sets = [("synthetic", synthetic_sources(synthetic, CALIBRATION_SCENES, 512), 1)]
    if data:
        train, _ = split_real(real_panoramas(*data))
        sets.insert(0, ("real", real_sources(train), real_poses))
    caches = [
        build_pose_cache(
            workdir / name,
            sources,
            poses.dealt_poses(count, len(sources), CALIBRATION_SEED),
            hw,
            CALIBRATION_SEED,
            name,
        )
        for name, sources, count in sets
        if sources and count
    ]
    return np.concatenate([np.asarray(cache.images) for cache in caches])


def quantize_upright(
    models_dir: Path,
    source: str,
    target: str,
    images: np.ndarray,
    method: str = "minmax",
    batch_size: int = 8,
) -> Path:
    """Write ``<models_dir>/<target>.onnx`` and its manifest from ``<source>.json``; returns
    the manifest's path. ``images``: uint8 calibration samples at the model's input size."""
    manifest = load_manifest(models_dir / f"{source}.json")
    spec = manifest.input
    normalised = preprocess.normalise(images, spec.mean, spec.std)
    batches = [normalised[i : i + batch_size] for i in range(0, len(normalised), batch_size)]
    out = models_dir / f"{target}.onnx"
    methods = {"minmax": CalibrationMethod.MinMax, "percentile": CalibrationMethod.Percentile}
    with tempfile.TemporaryDirectory() as tmp:
        prepared = Path(tmp) / "prepared.onnx"
        quant_pre_process(str(manifest.path), str(prepared))
        convolutions = [n.name for n in onnx.load(str(prepared)).graph.node if n.op_type == "Conv"]
        quantize_static(
            str(prepared),
            str(out),
            _Batches(batches, spec.name),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            reduce_range=True,
            calibrate_method=methods[method],
            nodes_to_exclude=[convolutions[0], convolutions[-1]],
        )
    target_manifest = models_dir / f"{target}.json"
    write_manifest(
        target_manifest,
        {
            **manifest.to_json(),
            "name": f"{manifest.name}-int8",
            "file": out.name,
            "quantization": {
                "from": manifest.path.name,
                "format": "QDQ, int8 weights per channel in 7 bits (reduce_range), uint8 "
                "activations; the first "
                "convolution and the regression layer stay float32",
                "calibration": f"{method}, {len(images)} tilted samples",
            },
        },
    )
    return target_manifest


def run(args: argparse.Namespace) -> int:
    """The ``quantize-upright`` command (arguments in ``service.cli.training``)."""
    models_dir = Path(args.models or DEFAULT_MODELS_DIR)
    hw = load_manifest(models_dir / f"{args.source}.json").input
    with tempfile.TemporaryDirectory() as tmp:
        images = calibration_images(
            args.data,
            args.real_poses,
            args.synthetic,
            (hw.height, hw.width),
            Path(args.workdir or tmp),
        )
        manifest = quantize_upright(models_dir, args.source, args.target, images, args.method)
    print(f"wrote {manifest} and its ONNX file ({len(images)} calibration samples)")
    return 0
