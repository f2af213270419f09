"""AxisUp: which of the six signed axes of a panorama's frame points to the world's up.

The model sees a panorama aligned with a candidate frame (a room's three axes from vanishing
points, or a CNN's up vector as +z) and gives the probabilities of +x, -x, +y, -y, +z, -z
(``AXES``, the manifest's ``axes``). Deciding among six orientations is an easier problem than
regressing a vector, like telling a photo's 0/90/180/270 degree turn. Test-time augmentation:
the 4 quarter-turn column shifts x 2 mirrors map the six axes onto themselves exactly, so each
view's probabilities are permuted back to the input's axes and averaged.
"""

from __future__ import annotations

import time
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.geometry import sphere
from service.inference import preprocess
from service.inference.manifest import (
    DEFAULT_MODELS_DIR,
    ModelManifest,
    load_manifest,
    manifest_path,
)
from service.inference.sessions import CPU, Providers, create_session, run_single_output

AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
AXIS_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")
UP_AXIS, DOWN_AXIS = AXIS_NAMES.index("+z"), AXIS_NAMES.index("-z")
DEFAULT_AXIS_MODEL = "upright-axis"


@dataclass(frozen=True)
class AxisViews:
    """How many test-time views AxisUp averages (the first ``count`` of ``exact_axis_views``),
    and an early exit: the first ``first`` views answer alone when their mean gives the chosen
    axis a probability of at least ``sure`` (``first`` 0: always every view)."""

    count: int = 8
    first: int = 0
    sure: float = 1.0


@dataclass(frozen=True)
class AxisDecision:
    """The six probabilities (``AXES`` order) for the input's frame, the chosen axis index
    and its probability, and the time of the passes (milliseconds)."""

    probabilities: np.ndarray
    axis: int
    probability: float
    inference_ms: float

    @property
    def direction(self) -> np.ndarray:
        """The chosen signed axis as a unit vector in the input's frame."""
        return AXES[self.axis]


def axis_permutation(transform: np.ndarray) -> np.ndarray:
    """``perm`` with ``AXES[perm[k]] = transform.T @ AXES[k]`` for a transform that maps the
    six axes onto themselves (a quarter turn about z, a mirror): the view's axis k is the
    input's axis perm[k]."""
    back = AXES @ transform  # row k: transform.T @ AXES[k]
    return np.argmax(back @ AXES.T, axis=1)


def exact_axis_views(image: np.ndarray, count: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """The first ``count`` of the 4 quarter-turn column shifts x 2 mirrors of an (H, W, 3)
    model input, in the order identity, mirror, half turn, its mirror, the quarter turns.

    Returns (views (count, H, W, 3), perms (count, 6)), ``perms`` as in ``axis_permutation``.
    """
    width = image.shape[1]
    views, perms = [], []
    for quarter in (0, 2, 1, 3):
        shift = quarter * width // 4
        shifted = np.roll(image, shift, axis=1)
        to_view = sphere.column_shift_rotation(shift, width)
        for mirrored in (False, True):
            views.append(shifted[:, ::-1] if mirrored else shifted)
            forward = sphere.MIRROR @ to_view if mirrored else to_view
            perms.append(axis_permutation(forward))
    return np.stack(views[:count]), np.stack(perms[:count])


class AxisClassifier:
    """An ONNX AxisUp model with its manifest."""

    def __init__(
        self, manifest: ModelManifest, threads: int = 0, providers: Providers = CPU
    ) -> None:
        if manifest.task != "upright_axis" or manifest.output.get("kind") != "axis_probabilities":
            raise ValueError(f"{manifest.path}: not an axis_probabilities upright_axis model")
        if tuple(manifest.output.get("axes", ())) != AXIS_NAMES:
            raise ValueError(f"{manifest.path}: axes must be {AXIS_NAMES}")
        self.manifest = manifest
        self.session = create_session(manifest, threads, providers)

    @classmethod
    def from_models_dir(
        cls,
        models_dir: str | Path = DEFAULT_MODELS_DIR,
        name: str = DEFAULT_AXIS_MODEL,
        threads: int = 0,
    ) -> AxisClassifier:
        """Load ``<models_dir>/<name>.json`` and the ONNX file it names."""
        return cls(load_manifest(manifest_path(models_dir, name)), threads)

    @property
    def input_hw(self) -> tuple[int, int]:
        return self.manifest.input.height, self.manifest.input.width

    def model_input(self, image: np.ndarray) -> np.ndarray:
        """Any decoded panorama -> RGB uint8 at the model's input size (area downscale)."""
        return preprocess.model_input(image, self.input_hw)

    def predict(self, inputs: np.ndarray, pool: Executor | None = None) -> np.ndarray:
        """(N, 6) probabilities for (N, H, W, 3) uint8 inputs already at the model's size
        (``pool``: see ``run_single_output``)."""
        spec = self.manifest.input
        out = run_single_output(
            self.session, self.manifest, preprocess.normalise(inputs, spec.mean, spec.std), pool
        )
        return np.asarray(out, np.float64)

    def decide(
        self, image: np.ndarray, views: AxisViews | None = None, pool: Executor | None = None
    ) -> AxisDecision:
        """The signed axis of ``image``'s frame that points up (any size, 2:1): the mean of
        its probabilities over the test-time ``views`` (default: all eight; with a ``pool``
        a batch of them runs in two halves at once)."""
        views = views or AxisViews()
        model_input = self.model_input(image)
        start = time.perf_counter()
        inputs, perms = exact_axis_views(model_input, views.count)
        per_view = np.zeros((len(inputs), 6))
        head = views.first if 0 < views.first < len(inputs) else len(inputs)
        for k, p in zip(range(head), self.predict(inputs[:head], pool), strict=True):
            per_view[k, perms[k]] = p
        if head < len(inputs) and per_view[:head].mean(axis=0).max() < views.sure:
            rest = self.predict(inputs[head:], pool)
            for k, p in zip(range(head, len(inputs)), rest, strict=True):
                per_view[k, perms[k]] = p
            head = len(inputs)
        probabilities = per_view[:head].mean(axis=0)
        axis = int(np.argmax(probabilities))
        elapsed = (time.perf_counter() - start) * 1000.0
        return AxisDecision(probabilities, axis, float(probabilities[axis]), elapsed)
