"""360 depth estimation with any ONNX model described by a manifest.

The manifest (``service.manifest``) says the input size and normalisation and what the output
means; this wrapper turns it into depth along the ray (metres when the model is metric,
relative otherwise). Another exported panorama depth model (OmniDepth, UniFuse, a
Depth-Anything-style model) drops in by writing its manifest:

    output.kind: "depth" | "inverse_depth" | "disparity"   (depth = scale * x or scale / x)
    output.metric: true | false;  output.scale: float (default 1);  output.valid_range: [lo, hi]

Outputs of shape (N, 1, h, w) or (N, h, w) are accepted; h x w need not be the input size.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.geometry import resample
from service.inference import preprocess
from service.inference.manifest import DEFAULT_MODELS_DIR, ModelManifest, load_manifest
from service.inference.sessions import create_session, run_single_output
from service.io import pixels

OUTPUT_KINDS = ("depth", "inverse_depth", "disparity")


@dataclass(frozen=True)
class DepthPrediction:
    """One prediction: ``depth`` (H, W) float32 along the ray (metres when the model is
    metric), 0 = invalid; ``inference_ms``: the model's own time for this call."""

    depth: np.ndarray
    inference_ms: float


class DepthEstimator:
    """An ONNX depth model and its manifest."""

    def __init__(self, manifest: ModelManifest, threads: int = 0) -> None:
        if manifest.task != "depth":
            raise ValueError(f"{manifest.path}: manifest task is {manifest.task!r}, not 'depth'")
        kind = manifest.output.get("kind")
        if kind not in OUTPUT_KINDS:
            raise ValueError(f"{manifest.path}: output kind {kind!r} is not one of {OUTPUT_KINDS}")
        self.manifest = manifest
        self.kind = kind
        self.scale = float(manifest.output.get("scale", 1.0))
        low, high = manifest.output.get("valid_range", [0.0, float("inf")])
        self.valid_range = (float(low), float(high))
        self.metric = bool(manifest.output.get("metric", False))
        self.session = create_session(manifest, threads)

    @property
    def unit(self) -> str:
        """What a depth value means: metres when the manifest says ``metric``, else relative."""
        if self.metric:
            return "metres along the ray; 0 = invalid"
        return "relative distance along the ray (scale unknown, not metres); 0 = invalid"

    @classmethod
    def from_models_dir(
        cls, models_dir: str | Path = DEFAULT_MODELS_DIR, name: str = "depth", threads: int = 0
    ) -> DepthEstimator:
        return cls(load_manifest(Path(models_dir) / f"{name}.json"), threads)

    @property
    def input_hw(self) -> tuple[int, int]:
        return self.manifest.input.height, self.manifest.input.width

    def model_input(self, image: np.ndarray) -> np.ndarray:
        """Any decoded panorama -> RGB uint8 at the model's input size (area downscale)."""
        return preprocess.model_input(image, self.input_hw)

    def predict_model_size(self, image: np.ndarray) -> DepthPrediction:
        """Depth at the model's output size for one panorama."""
        spec = self.manifest.input
        x = self.model_input(image)
        start = time.perf_counter()
        raw = run_single_output(
            self.session, self.manifest, preprocess.normalise(x, spec.mean, spec.std)
        )
        inference_ms = (time.perf_counter() - start) * 1000.0
        raw = np.asarray(raw, np.float32).reshape(raw.shape[-2:])
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = raw * self.scale if self.kind == "depth" else self.scale / raw
        low, high = self.valid_range
        valid = np.isfinite(depth) & (depth >= low) & (depth <= high) & (depth > 0)
        return DepthPrediction(np.where(valid, depth, 0.0).astype(np.float32), inference_ms)

    def predict(self, image: np.ndarray) -> DepthPrediction:
        """Depth of a panorama at the panorama's own size, no alignment.

        The model-size prediction is resampled with the rotation core (identity rotation,
        depth-safe), so longitude wraps at the seam.
        """
        small = self.predict_model_size(image)
        full = resample_depth(small.depth, np.eye(3), image.shape[:2])
        return DepthPrediction(full, small.inference_ms)


def resample_depth(
    depth: np.ndarray, rotation_matrix: np.ndarray, out_hw: tuple[int, int], threads: int = 1
) -> np.ndarray:
    """out(d) = depth(R^T d) at ``out_hw``, depth-safe (``resample.rotate_depth``); the model's
    output is made 2:1 first."""
    height, width = depth.shape
    if width != 2 * height:
        depth = pixels.resize_image(depth, (height, 2 * height))
    depth = np.ascontiguousarray(depth, np.float32)
    return resample.rotate_depth(depth, rotation_matrix, out_hw, threads=threads)
