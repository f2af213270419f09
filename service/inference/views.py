"""The views' opinion: which of a frame's six signed axes is up, judged from pinhole views
at a resolution where objects are recognisable.

AxisUp sees the whole panorama at 320x160, where a room's sink, lamps, cars or writing are a
few pixels. Here the panorama (area-downscaled to at most ``WORKING_HW``) is cut into the six
faces of a cube aligned with a candidate frame (``FACES``, upright views as
``view_sets.upright_rotation`` turns them), pinhole views
of the manifest's ``fov_deg`` at its input size, and a fine-tuned ImageNet EfficientNet-Lite
says for each where the world's up lies in the view's own frame: one of the camera's six
signed axes, in ``AXES`` order (+x: the view looks up, at a ceiling or a sky; -x: down, at a
floor; +y: up is to the image's left; -y: to its right; +z: the view is upright; -z: upside
down). Each face maps the camera's axes onto the frame's exactly, so every view's
probabilities move onto the frame's axes, and their logarithms summed over the views are the
*evidence* over the frame's six axes (``ViewEvidence.log_evidence``), a product of experts.
``OrientationPrior.posterior`` weighs it with the power of the manifest's ``evidence_power``
for the prior (fitted on training-side data: the views are not independent).

Cost only where it is needed: two side faces of AxisUp's axis are judged first
(``first_faces``), and where they alone give that axis a posterior of at least the manifest's
``first_sure`` (chosen on training-side data so that they never confirm a wrong axis there),
the other four are not cut (``pipeline.upright.SecondOpinion``).
"""

from __future__ import annotations

import time
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.geometry import perspective, view_sets
from service.inference import preprocess
from service.inference.axis import AXES, axis_permutation
from service.inference.manifest import (
    DEFAULT_MODELS_DIR,
    ModelManifest,
    load_manifest,
    manifest_path,
)
from service.inference.sessions import CPU, Providers, create_session, run_single_output
from service.io import pixels

DEFAULT_VIEWS_MODEL = "upright-views"
WORKING_HW = (512, 1024)  # the views are cut from the panorama at most this large
# the cube's faces along the six axes (AXES order), upright: image up +z, the poles' -x / +x
FACES = np.rint(np.stack([view_sets.upright_rotation(axis) for axis in AXES]))
# FACE_PERMS[f][k]: the frame axis (AXES index) that face f's camera axis k lies on
FACE_PERMS = np.stack([axis_permutation(face.T) for face in FACES])
ALL_FACES = tuple(range(len(FACES)))


def first_faces(axis: int) -> tuple[int, int]:
    """Two side faces of a frame ``axis`` (an ``AXES`` index): the faces along the first two
    frame axes perpendicular to it, one from each of the other two pairs."""
    pairs = [pair for pair in ((0, 1), (2, 3), (4, 5)) if axis not in pair]
    return pairs[0][0], pairs[1][0]


def working_image(image: np.ndarray) -> np.ndarray:
    """A decoded panorama as RGB uint8, area-downscaled to ``WORKING_HW`` when larger: what
    the views are cut from (training and inference alike)."""
    rgb = pixels.to_rgb8(image)
    return pixels.resize_image(rgb, WORKING_HW) if rgb.shape[0] > WORKING_HW[0] else rgb


def face_rotations(frame: np.ndarray) -> np.ndarray:
    """(6, 3, 3) view rotations in the panorama's frame of the cube faces of a candidate
    ``frame`` (a rotation taking the frame's axes to x, y, z, as ``frame_rotation`` gives)."""
    return np.asarray(frame).T @ FACES


def on_frame_axes(probabilities: np.ndarray, faces: tuple[int, ...]) -> np.ndarray:
    """(..., len(faces), 6) probabilities over each face's camera axes moved onto the frame's
    axes (``FACE_PERMS``)."""
    out = np.zeros_like(probabilities, dtype=float)
    for row, face in enumerate(faces):
        out[..., row, FACE_PERMS[face]] = probabilities[..., row, :]
    return out


def log_evidence(per_view: np.ndarray) -> np.ndarray:
    """(..., 6): the logarithms of (..., faces, 6) probabilities on the frame's axes, summed
    over the faces (each clipped at 1e-6)."""
    return np.log(np.clip(per_view, 1e-6, 1.0)).sum(axis=-2)


def frame_views(
    working: np.ndarray,
    frame: np.ndarray,
    fov_deg: float,
    size: int,
    faces: tuple[int, ...] = ALL_FACES,
) -> np.ndarray:
    """(len(faces), size, size, 3) uint8: the cube ``faces`` of ``frame`` (``face_rotations``)
    cut from a ``working_image``, bilinear."""
    rotations = face_rotations(frame)[list(faces)]
    return perspective.perspective_views(working, rotations, fov_deg, (size, size))


def view_labels(frame: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(6, 3): the world's unit up ``up`` (panorama frame) in each face's camera frame; the
    nearest of ``AXES`` is that view's class."""
    return np.einsum("fji,j->fi", face_rotations(frame), np.asarray(up, float))


@dataclass(frozen=True)
class ViewEvidence:
    """The views' opinion on a frame: ``faces``, the cube faces judged (``FACES`` indices);
    ``per_view`` (len(faces), 6), each one's probabilities moved onto the frame's axes
    (``AXES`` order); ``inference_ms``, cutting and judging them."""

    faces: tuple[int, ...]
    per_view: np.ndarray
    inference_ms: float

    @property
    def log_evidence(self) -> np.ndarray:
        """(6,) the logarithms of ``per_view`` summed over the faces (``log_evidence``)."""
        return log_evidence(self.per_view)

    @property
    def axis(self) -> int:
        """The frame axis the evidence favours."""
        return int(np.argmax(self.log_evidence))

    def merged(self, other: ViewEvidence) -> ViewEvidence:
        """The evidence of both sets of faces."""
        return ViewEvidence(
            self.faces + other.faces,
            np.concatenate([self.per_view, other.per_view]),
            self.inference_ms + other.inference_ms,
        )


class ViewJudge:
    """An ONNX views model (task ``upright_views``) with its manifest."""

    def __init__(
        self, manifest: ModelManifest, threads: int = 0, providers: Providers = CPU
    ) -> None:
        output = manifest.output
        if manifest.task != "upright_views" or output.get("kind") != "view_axis_probabilities":
            raise ValueError(f"{manifest.path}: not a view_axis_probabilities upright_views model")
        if manifest.input.height != manifest.input.width:
            raise ValueError(f"{manifest.path}: the views are square")
        powers = manifest.extra.get("evidence_power", {})
        if not {"any", "upright"} <= set(powers) or min(powers.values()) < 0:
            raise ValueError(f"{manifest.path}: evidence_power needs any and upright, >= 0")
        self.manifest = manifest
        self.fov_deg = float(output["fov_deg"])
        self.evidence_power = {name: float(power) for name, power in powers.items()}
        sure = manifest.extra.get("first_sure")
        self.first_sure = None if sure is None else float(sure)  # None: always every face
        self.session = create_session(manifest, threads, providers)

    @classmethod
    def from_models_dir(
        cls,
        models_dir: str | Path = DEFAULT_MODELS_DIR,
        name: str = DEFAULT_VIEWS_MODEL,
        threads: int = 0,
    ) -> ViewJudge:
        """Load ``<models_dir>/<name>.json`` and the ONNX file it names."""
        return cls(load_manifest(manifest_path(models_dir, name)), threads)

    @property
    def size(self) -> int:
        """The views' side in pixels."""
        return self.manifest.input.height

    def predict(self, views: np.ndarray, pool: Executor | None = None) -> np.ndarray:
        """(N, 6) probabilities, each view's camera axes, of (N, S, S, 3) uint8 views."""
        spec = self.manifest.input
        batch = preprocess.normalise(views, spec.mean, spec.std)
        return np.asarray(run_single_output(self.session, self.manifest, batch, pool), float)

    def judge(
        self,
        working: np.ndarray,
        frame: np.ndarray,
        pool: Executor | None = None,
        faces: tuple[int, ...] = ALL_FACES,
    ) -> ViewEvidence:
        """The views' evidence over ``frame``'s six axes from its cube ``faces``, cut from a
        ``working_image``."""
        start = time.perf_counter()
        views = frame_views(working, frame, self.fov_deg, self.size, faces)
        per_view = on_frame_axes(self.predict(views, pool), faces)
        return ViewEvidence(tuple(faces), per_view, (time.perf_counter() - start) * 1000.0)
