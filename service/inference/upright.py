"""Upright-vector estimation with an ONNX model and test-time augmentation.

The model sees the panorama resized to its manifest's input size. Test-time augmentation
shows it several rotated copies of that input, maps each prediction back to the input's frame
analytically, and combines them robustly. Two view sets: the *horizon views* (the default)
rotate the input so that the model's first, single-view estimate lies on the horizon, at 8
azimuths 45 degrees apart, each also turned by 90 degrees about that horizon direction (16
views: the CNN is most accurate near the horizon, and each view is a genuinely different
rotation); the *exact views* (the paper's) are 4 column shifts (exact yaw
rotations) x 2 left-right mirrors, ``sphere.column_shift_rotation`` and ``sphere.MIRROR``.
Vectors are unit length in the frame of docs/conventions.md; angles in degrees.
"""

from __future__ import annotations

import time
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.geometry import resample, sphere
from service.inference import preprocess
from service.inference.manifest import (
    DEFAULT_MODELS_DIR,
    DEFAULT_UPRIGHT_MODEL,
    ModelManifest,
    load_manifest,
    manifest_path,
)
from service.inference.sessions import CPU, Providers, create_session, run_single_output

TTA_SHIFT_FRACTIONS = (0.0, 0.25, 0.5, 0.75)
HORIZON_VIEW_AZIMUTHS_DEG = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
HORIZON_VIEW_TURNS_DEG = (0.0, 90.0)  # turns of each horizon view about its horizon direction


@dataclass(frozen=True)
class UprightEstimate:
    """An estimated up vector with its augmented views.

    ``views``: the (n, 3) per-view estimates mapped back to the input frame. ``spread_deg``:
    median angle between the views and ``vector`` (None for a single view). ``confidence`` in
    [0, 1] falls with the spread (0.5 at 5 degrees); None without augmentation.
    ``flipped_suspect``: some views point more than 90 degrees away from the others (up/down
    confusion).
    """

    vector: np.ndarray
    views: np.ndarray
    spread_deg: float | None
    confidence: float | None
    flipped_suspect: bool
    model: str
    inference_ms: float


def agreement_confidence(angle_deg: float) -> float:
    """Confidence in [0, 1] for an angle between estimates that should agree: 1 at 0 degrees,
    0.5 at 5 degrees, falling as 1 / (1 + (angle / 5)^2)."""
    return float(1.0 / (1.0 + (angle_deg / 5.0) ** 2))


def polar_azimuth_to_vector(angles_deg: np.ndarray) -> np.ndarray:
    """(N, 2) polar angle from +z and azimuth from +x towards +y, degrees -> (N, 3) unit vectors."""
    polar, azimuth = np.radians(angles_deg[:, 0]), np.radians(angles_deg[:, 1])
    return np.stack(
        [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)], axis=1
    )


def vector_to_polar_azimuth(vectors: np.ndarray) -> np.ndarray:
    """Inverse of ``polar_azimuth_to_vector``: polar in [0, 180], azimuth in [0, 360)."""
    v = vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)
    polar = np.degrees(np.arccos(np.clip(v[..., 2], -1.0, 1.0)))
    azimuth = np.degrees(np.arctan2(v[..., 1], v[..., 0])) % 360.0
    return np.stack([polar, azimuth], axis=-1)


def shift_mirror_views(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 4 column shifts x 2 mirrors of an (H, W, 3) model input.

    Returns (views (8, H, W, 3), back (8, 3, 3)) with ``back[k] @ v_view = v_input``.
    """
    width = image.shape[1]
    views, back = [], []
    for fraction in TTA_SHIFT_FRACTIONS:
        shift = round(fraction * width)
        shifted = np.roll(image, shift, axis=1)
        to_view = sphere.column_shift_rotation(shift, width)
        for mirrored in (False, True):
            views.append(shifted[:, ::-1] if mirrored else shifted)
            forward = sphere.MIRROR @ to_view if mirrored else to_view
            back.append(np.linalg.inv(forward))
    return np.stack(views), np.stack(back)


def horizon_views(image: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An (H, W, 3) model input rotated so that the direction ``v`` lies on the horizon, at
    each azimuth of ``HORIZON_VIEW_AZIMUTHS_DEG``, and then turned about that horizon
    direction by each angle of ``HORIZON_VIEW_TURNS_DEG`` (bilinear, at the input's size).

    Returns (views (n, H, W, 3), back (n, 3, 3)), azimuth-major (the turns of one azimuth
    are neighbours), with ``back[k] @ v_view = v_input``.
    """
    to_up = sphere.align_rotation(v)
    views, back = [], []
    for azimuth in HORIZON_VIEW_AZIMUTHS_DEG:
        target = sphere.lonlat_to_direction(np.radians(azimuth), 0.0)
        to_target = sphere.align_rotation(target).T @ to_up  # v -> target
        for turn in HORIZON_VIEW_TURNS_DEG:
            forward = sphere.axis_angle_matrix(target, np.radians(turn)) @ to_target
            views.append(resample.rotate(image, forward))
            back.append(forward.T)
    return np.stack(views), np.stack(back)


def combine_views(vectors: np.ndarray) -> tuple[np.ndarray, float, bool]:
    """Robust mean direction of (n, 3) unit vectors: (vector, spread in degrees, flipped).

    Starts from the normalised mean of the views in the majority hemisphere, then reweights
    twice with weights 1 / (1 + (angle / 2 deg)^2), so outliers pull little.
    """
    pairwise = vectors @ vectors.T
    majority = (pairwise > 0).sum(axis=1)
    anchor = vectors[int(np.argmax(majority))]
    flipped = bool(np.any(vectors @ anchor < 0))
    agree = vectors[vectors @ anchor >= 0]
    estimate = sphere.as_unit_vector(agree.mean(axis=0))
    for _ in range(2):
        angles = sphere.angular_error_deg(agree, estimate)
        weights = 1.0 / (1.0 + (np.asarray(angles) / 2.0) ** 2)
        estimate = sphere.as_unit_vector((agree * weights[:, None]).sum(axis=0))
    spread = float(np.median(sphere.angular_error_deg(vectors, estimate)))
    return estimate, spread, flipped


class UprightEstimator:
    """An ONNX upright model (VectorUp or AnglesUp) with its manifest."""

    def __init__(
        self, manifest: ModelManifest, threads: int = 0, providers: Providers = CPU
    ) -> None:
        if manifest.task != "upright":
            raise ValueError(f"{manifest.path}: manifest task is {manifest.task!r}, not 'upright'")
        kind = manifest.output.get("kind")
        if kind not in ("unit_vector", "polar_azimuth_deg"):
            raise ValueError(f"{manifest.path}: unknown upright output kind {kind!r}")
        self.manifest = manifest
        self.session = create_session(manifest, threads, providers)

    @classmethod
    def from_models_dir(
        cls,
        models_dir: str | Path = DEFAULT_MODELS_DIR,
        name: str = DEFAULT_UPRIGHT_MODEL,
        threads: int = 0,
    ) -> UprightEstimator:
        """Load ``<models_dir>/<name>.json`` and the ONNX file it names."""
        return cls(load_manifest(manifest_path(models_dir, name)), threads)

    @property
    def input_hw(self) -> tuple[int, int]:
        return self.manifest.input.height, self.manifest.input.width

    def model_input(self, image: np.ndarray) -> np.ndarray:
        """Any decoded panorama -> RGB uint8 at the model's input size (area downscale)."""
        return preprocess.model_input(image, self.input_hw)

    def predict(self, inputs: np.ndarray, pool: Executor | None = None) -> np.ndarray:
        """Unit vectors (N, 3) for (N, H, W, 3) uint8 inputs already at the model's size
        (``pool``: see ``run_single_output``)."""
        spec = self.manifest.input
        raw = run_single_output(
            self.session, self.manifest, preprocess.normalise(inputs, spec.mean, spec.std), pool
        ).astype(np.float64)
        if self.manifest.output["kind"] == "polar_azimuth_deg":
            raw = polar_azimuth_to_vector(raw)
        return raw / np.linalg.norm(raw, axis=1, keepdims=True).clip(1e-12)

    def estimate(
        self,
        image: np.ndarray,
        augment: bool = True,
        exact_views: bool = False,
        first: np.ndarray | None = None,
        pool: Executor | None = None,
    ) -> UprightEstimate:
        """The up vector of a panorama (any size, 2:1); ``augment`` = TTA, the 16 horizon
        views around a first single-view estimate (17 passes) or around ``first`` (16), or
        the 8 ``exact_views``; with a ``pool`` the views' batch runs in two halves at once."""
        model_input = self.model_input(image)
        start = time.perf_counter()
        if augment:
            if exact_views:
                views, back = shift_mirror_views(model_input)
            else:
                if first is None:
                    first = self.predict(model_input[None])[0]
                views, back = horizon_views(model_input, first)
            vectors = np.einsum("kij,kj->ki", back, self.predict(views, pool))
            vector, spread, flipped = combine_views(vectors)
        else:
            vectors = self.predict(model_input[None])
            vector, spread, flipped = vectors[0], None, False
        elapsed = (time.perf_counter() - start) * 1000.0
        return UprightEstimate(
            vector=vector,
            views=vectors,
            spread_deg=spread,
            confidence=agreement_confidence(spread) if augment else None,
            flipped_suspect=flipped,
            model=self.manifest.name,
            inference_ms=elapsed,
        )
