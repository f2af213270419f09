"""Depth estimation with any ONNX model described by a manifest (``inference.manifest``).

``DepthSession`` runs a depth model on a batch of images and hands back its raw output
(``RawDepth``), with the usable pixels and its confidence. ``DepthEstimator`` is an
equirectangular model whose depth is known up to a scale (the bundled one): its output
becomes depth along the ray (metres when the model is metric, relative otherwise), from its
``views`` test-time symmetries. Another exported panorama depth model (OmniDepth, UniFuse, a
Depth-Anything-style model) drops in by writing its manifest::

    output.kind: "depth" | "inverse_depth" | "disparity"   (depth = scale * x or scale / x)
    output.metric: true | false;  output.scale: float (default 1);  output.valid_range: [lo, hi]
    output.views: 1 | 2 | 4   (default 1; test-time views, see ``view_images``)

``PerspectiveEstimator`` runs a pinhole model on views of a panorama (with their intrinsics
where its manifest asks for them); turning views, or an affine output, into a panorama's
depth is the pipeline's (``pipeline.panorama_depth``). Outputs of shape (N, 1, h, w),
(N, h, w) or (N, h, w, 1) are accepted; h x w need not be the input size.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from service.geometry import resample
from service.geometry.perspective import perspective_focal
from service.inference import preprocess
from service.inference.manifest import (
    DEFAULT_MODELS_DIR,
    ModelManifest,
    depth_output,
    load_manifest,
    manifest_path,
)
from service.inference.sessions import CPU, Providers, create_session, run_outputs
from service.io import pixels

VIEW_COUNTS = (1, 2, 4)


@dataclass(frozen=True)
class DepthPrediction:
    """One prediction: ``depth`` (H, W) float32 along the ray (metres when the model is
    metric), 0 = invalid; ``inference_ms``: the model's own time for this call; ``image``:
    the panorama as the model saw it (RGB uint8 at its input size), None where not kept;
    ``alignment``: how a perspective or affine model's views were made one depth
    (``pipeline.view_alignment``), None for a single equirectangular forward."""

    depth: np.ndarray
    inference_ms: float
    image: np.ndarray | None = None
    alignment: object | None = None


@dataclass(frozen=True)
class RawDepth:
    """A depth model's output before it is depth: ``values`` (N, h, w) float32 as the model
    gave them, ``usable`` (N, h, w) bool (finite, confident enough, and for an affine output
    within its ``valid_range``), ``confidence`` (N, h, w) or None, ``inference_ms``."""

    values: np.ndarray
    usable: np.ndarray
    confidence: np.ndarray | None
    inference_ms: float


def output_planes(output: np.ndarray, count: int) -> np.ndarray:
    """A model output of shape (N, 1, h, w), (N, h, w) or (N, h, w, 1) as (N, h, w) float32;
    ``ValueError`` for any other (several maps per image cannot be one depth)."""
    planes = np.asarray(output, np.float32)
    if planes.ndim == 4 and planes.shape[1] == 1:
        planes = planes[:, 0]
    elif planes.ndim == 4 and planes.shape[3] == 1:
        planes = planes[..., 0]
    if planes.ndim != 3 or len(planes) != count:
        raise ValueError(f"a depth output must be one map per image. Got shape {output.shape}.")
    return planes


class DepthSession:
    """An ONNX depth model, its manifest and its parsed output (``DepthOutput``), on the
    execution ``providers`` given (``sessions.create_session``)."""

    def __init__(
        self, manifest: ModelManifest, threads: int = 0, providers: Providers = CPU
    ) -> None:
        self.manifest = manifest
        self.output = depth_output(manifest)
        self.kind = self.output.kind
        self.scale = self.output.scale
        self.valid_range = self.output.valid_range
        self.metric = self.output.metric
        self.session = create_session(manifest, threads, providers)

    @property
    def unit(self) -> str:
        """What a depth value means: metres when the manifest says ``metric``, else relative."""
        if self.metric:
            return "metres along the ray; 0 = invalid"
        return "relative distance along the ray (scale unknown, not metres); 0 = invalid"

    def forward(
        self,
        images: np.ndarray,
        pool: Executor | None = None,
        extra: Mapping[str, np.ndarray] | None = None,
    ) -> RawDepth:
        """The raw output of a batch of RGB uint8 ``images`` (N, h, w, 3) at the model's input
        size, normalised as its manifest says, with ``extra`` inputs (intrinsics)."""
        spec = self.manifest.input
        feeds = {spec.name: preprocess.normalise(images, spec.mean, spec.std, spec.layout)}
        feeds.update(extra or {})
        names = [self.output.name or self.session.get_outputs()[0].name]
        if self.output.confidence is not None:
            names.append(self.output.confidence.name)
        start = time.perf_counter()
        outputs = run_outputs(self.session, feeds, names, pool)
        inference_ms = (time.perf_counter() - start) * 1000.0
        values = output_planes(outputs[0], len(images))
        usable = np.isfinite(values)
        confidence = None
        if self.output.confidence is not None:
            confidence = output_planes(outputs[1], len(images))
            usable &= confidence >= self.output.confidence.min
        if self.output.invariance == "affine":
            low, high = self.valid_range
            usable &= (values >= low) & (values <= high)
        return RawDepth(values, usable, confidence, inference_ms)

    def to_depth(
        self,
        raw: RawDepth,
        scales: np.ndarray | None = None,
        shifts: np.ndarray | None = None,
        factor: np.ndarray | float = 1.0,
    ) -> np.ndarray:
        """(N, h, w) depth along the ray of a raw output: ``scale * x`` or ``scale / x`` of
        x = (a y + b) k with each image's scale a and shift b (``scales``, ``shifts``; none:
        the output as it is) and the factor k that turns the output into a value along the
        ray (``pipeline.view_alignment``); 0 where not usable and, unless the output is
        affine (its range bounds the raw output), outside the valid range."""
        x = raw.values
        if scales is not None:
            a = np.asarray(scales, np.float32)[:, None, None]
            b = np.asarray(0.0 if shifts is None else shifts, np.float32).reshape(-1, 1, 1)
            x = (a * x + b) * np.asarray(factor, np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = x * self.scale if self.kind == "depth" else self.scale / x
        valid = np.isfinite(depth) & (depth > 0) & raw.usable
        if self.output.invariance != "affine":
            low, high = self.valid_range
            valid &= (depth >= low) & (depth <= high)
        return np.where(valid, depth, 0.0)

    def describe(self) -> dict[str, object]:
        """What ``GET /models`` says of it: projection, kind, distance, invariance, metric,
        input size, the ONNX file's bytes and the providers its session runs on."""
        spec = self.manifest.input
        return {
            "projection": self.manifest.projection,
            "kind": self.kind,
            "distance": self.output.distance,
            "invariance": self.output.invariance,
            "metric": self.metric,
            "input_size": [spec.height, spec.width] if spec.fixed else None,
            "file_bytes": self.manifest.path.stat().st_size,
            "providers": self.session.get_providers(),
        }


class DepthEstimator(DepthSession):
    """An equirectangular ONNX depth model whose output is known up to a scale at most."""

    def __init__(
        self,
        manifest: ModelManifest,
        threads: int = 0,
        views: int | None = None,
        providers: Providers = CPU,
    ) -> None:
        """``views``: test-time views (``view_images``); None: the manifest's (default 1)."""
        if manifest.task != "depth":
            raise ValueError(f"{manifest.path}: manifest task is {manifest.task!r}, not 'depth'")
        if manifest.projection != "equirectangular":
            raise ValueError(f"{manifest.path}: a {manifest.projection} model needs views")
        self.views = manifest.output.get("views", 1) if views is None else views
        if self.views not in VIEW_COUNTS:
            raise ValueError(f"depth views must be one of {VIEW_COUNTS}, not {self.views!r}")
        if self.views == 4 and (manifest.input.width or 2) % 2:
            raise ValueError(f"{manifest.path}: 4 views need an even input width")
        super().__init__(manifest, threads, providers)
        if self.output.invariance == "affine" and self.views != 1:
            raise ValueError(f"{manifest.path}: an affine output runs with one view")

    @classmethod
    def from_models_dir(
        cls, models_dir: str | Path = DEFAULT_MODELS_DIR, name: str = "depth", threads: int = 0
    ) -> DepthEstimator:
        return cls(load_manifest(manifest_path(models_dir, name)), threads)

    @property
    def input_hw(self) -> tuple[int, int]:
        """The model's input size (a dynamic model's for a 512 x 1024 panorama)."""
        return self.input_hw_for((512, 1024))

    def input_hw_for(self, image_hw: tuple[int, int]) -> tuple[int, int]:
        """The input size of a panorama of ``image_hw`` (fixed, or the manifest's rule)."""
        return self.manifest.input.size_for(image_hw)

    def model_input(self, image: np.ndarray) -> np.ndarray:
        """Any decoded panorama -> RGB uint8 at the model's input size (area downscale)."""
        return preprocess.model_input(image, self.input_hw_for(image.shape[:2]))

    def raw_model_size(
        self, image: np.ndarray, pool: Executor | None = None
    ) -> tuple[RawDepth, np.ndarray]:
        """The raw output of the manifest's ``views`` of a panorama (``view_images``, not yet
        mapped back) at the model's output size, and the panorama as the model saw it."""
        seen = self.model_input(image)
        return self.forward(view_images(seen, self.views), pool), seen

    def predict_model_size(
        self, image: np.ndarray, pool: Executor | None = None, up: np.ndarray | None = None
    ) -> DepthPrediction:
        """Depth at the model's output size for one panorama: the geometric mean of the
        manifest's ``views`` (``view_images``), each mapped back to the panorama; with a
        ``pool``, 4 views run as two halves at once (``run_outputs``). ``up`` (the world's
        up) is not needed by a depth known up to a scale. An affine output needs its shift
        solved first (``pipeline.panorama_depth``): ``ValueError``."""
        del up
        if self.output.invariance == "affine":
            raise ValueError(f"{self.manifest.path}: an affine output's shift is unknown")
        raw, seen = self.raw_model_size(image, pool)
        return DepthPrediction(merge_views(self.to_depth(raw)), raw.inference_ms, seen)

    def predict(self, image: np.ndarray, pool: Executor | None = None) -> DepthPrediction:
        """Depth of a panorama at the panorama's own size, no alignment (``at_input_size``)."""
        return at_input_size(self.predict_model_size(image, pool), image.shape[:2])

    def describe(self) -> dict[str, object]:
        return {**super().describe(), "views": self.views}


class PerspectiveEstimator(DepthSession):
    """A perspective (pinhole) ONNX depth model, run on views of a panorama."""

    def __init__(
        self, manifest: ModelManifest, threads: int = 0, providers: Providers = CPU
    ) -> None:
        if manifest.projection != "perspective":
            raise ValueError(f"{manifest.path}: projection is {manifest.projection!r}")
        super().__init__(manifest, threads, providers)
        if self.output.views != 1:
            raise ValueError(f"{manifest.path}: test-time views are for panorama models")

    def view_hw(self, wanted: int) -> tuple[int, int]:
        """The size of the views it runs on: its fixed input size, or a square of ``wanted``
        pixels made to fit its manifest's rule."""
        return self.manifest.input.size_for((wanted, wanted))

    def intrinsics(self, count: int, hw: tuple[int, int], fov_deg: float) -> dict[str, np.ndarray]:
        """The intrinsics input its manifest asks for (none: empty) of ``count`` views of
        ``hw`` pixels with horizontal field of view ``fov_deg``: principal point at the
        centre, square pixels (``geometry.perspective``)."""
        spec = self.manifest.input.intrinsics
        if spec is None:
            return {}
        height, width = hw
        focal = perspective_focal(width, fov_deg)
        if spec.form == "matrix":
            k = [[focal, 0.0, (width - 1) / 2.0], [0.0, focal, (height - 1) / 2.0], [0, 0, 1]]
            return {spec.name: np.tile(np.array(k, np.float32), (count, 1, 1))}
        value = fov_deg if spec.form == "fov_deg" else focal
        rank = next(len(i.shape) for i in self.session.get_inputs() if i.name == spec.name)
        return {spec.name: np.full((count, 1)[:rank], value, np.float32)}

    def run(self, views: np.ndarray, fov_deg: float, pool: Executor | None = None) -> RawDepth:
        """The raw output of ``views`` (N, h, w, 3) RGB uint8 of horizontal field of view
        ``fov_deg``, resized to the views' size where the model answers at another one."""
        hw = views.shape[1:3]
        raw = self.forward(views, pool, self.intrinsics(len(views), hw, fov_deg))
        if raw.values.shape[1:] == hw:
            return raw

        def resized(planes: np.ndarray) -> np.ndarray:
            size = (hw[1], hw[0])
            return np.stack([cv2.resize(p, size, interpolation=cv2.INTER_LINEAR) for p in planes])

        usable = resized(raw.usable.astype(np.float32)) > 1.0 - 1e-6
        values = np.where(raw.usable, raw.values, 0.0).astype(np.float32)
        confidence = None if raw.confidence is None else resized(raw.confidence)
        return RawDepth(resized(values), usable, confidence, raw.inference_ms)


def at_input_size(prediction: DepthPrediction, hw: tuple[int, int]) -> DepthPrediction:
    """A model-size prediction at a panorama's size ``hw``: resampled with the rotation core
    (identity rotation, depth-safe), so longitude wraps at the seam."""
    full = resample_depth(prediction.depth, np.eye(3), hw)
    return DepthPrediction(full, prediction.inference_ms, prediction.image, prediction.alignment)


def view_images(image: np.ndarray, views: int) -> np.ndarray:
    """(H, W, 3) panorama -> (views, H, W, 3): exact symmetries of the sphere, no resampling.

    1: the panorama; 2: and its mirror (longitude reversed); 4: and the half turn (columns
    rolled by W / 2) and its mirror. ``merge_views`` undoes each.
    """
    if views == 1:
        return image[None]
    out = [image, image[:, ::-1]]
    if views == 4:
        turned = np.roll(image, image.shape[1] // 2, axis=1)
        out += [turned, turned[:, ::-1]]
    return np.ascontiguousarray(np.stack(out))


def merge_views(depths: np.ndarray) -> np.ndarray:
    """(views, h, w) depth of ``view_images``'s views (0 = invalid) -> (h, w) float32, the
    geometric mean over the views valid at each pixel once each is mapped back; 0 where none
    is valid. One view is returned as it is."""
    if len(depths) == 1:
        return depths[0].astype(np.float32)
    back = depths.copy()
    back[1::2] = depths[1::2, :, ::-1]  # the mirrors undone
    back[2:] = np.roll(back[2:], -(depths.shape[2] // 2), axis=2)  # the half turns undone
    valid = back > 0
    count = valid.sum(axis=0)
    log_sum = np.where(valid, np.log(np.where(valid, back, 1.0)), 0.0).sum(axis=0)
    mean = np.exp(log_sum / np.maximum(count, 1))
    return np.where(count > 0, mean, 0.0).astype(np.float32)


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
