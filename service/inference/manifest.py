"""Model manifests: what a shipped ONNX file expects and what its output means.

A manifest is a JSON file beside the model. Dropping in another model means writing its
manifest, not changing code. Fields::

    {"name": "...", "task": "upright" | "depth", "file": "upright.onnx",
     "input":  {"name": "image", "height": 221, "width": 442, "layout": "NCHW",
                "mean": [...], "std": [...]},           # (x / 255 - mean) / std, RGB
     "output": {"name": "...", "kind": "...", ...},      # task-specific, see below
     "model_card": "UPRIGHT_MODEL_CARD.md"}

Upright output kinds: ``unit_vector`` (N, 3) in the frame of docs/conventions.md, or
``polar_azimuth_deg`` (N, 2): polar angle from +z in [0, 180), azimuth in [0, 360) measured
from +x towards +y. Upright inputs have a fixed size.

A depth manifest (``DepthOutput``) adds::

    "projection": "equirectangular" | "perspective",     # default equirectangular
    "input":  {... "layout": "NCHW" | "NHWC",
               "height": h, "width": w                  # a fixed size, or a dynamic one:
               "multiple_of": 14, "longest_side": 518,  # sides rounded down to a multiple
               "intrinsics": {"name": "K", "form": "matrix" | "fov_deg" | "focal_px"}},
    "output": {"name": "depth", "kind": "depth" | "inverse_depth" | "disparity",
               "distance": "ray" | "planar",            # along the ray, or z on the optical axis
               "invariance": "none" | "scale" | "affine",
               "metric": true | false, "scale": 1.0, "valid_range": [lo, hi],
               "confidence": {"name": "conf", "min": 0.0},   # optional second output
               "views": 1 | 2 | 4}                      # equirectangular test-time symmetries

``kind`` depth is scale * x, inverse_depth and disparity scale / x (a disparity is an inverse
planar depth up to the scale). ``invariance``: what the output leaves unknown, per image
(per view for a perspective model): nothing (metric models), a scale, or a scale and a shift
in the output's own space (affine: x = a * truth + b). ``valid_range`` bounds the depth that
the output converts to (``scale * x`` or ``scale / x``); for an affine model, whose shift is
unknown until it is solved, it bounds the raw output ``x`` instead. The intrinsics input is
(N, 3, 3) pixels for ``matrix``, the horizontal field of view in degrees or the focal length
in pixels, (N,) or (N, 1), for the others. Defaults keep older depth manifests valid:
equirectangular, along the ray, invariance ``none`` when metric and ``scale`` otherwise.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
"""The models folder shipped with the package (manifests beside their ONNX files)."""
DEFAULT_UPRIGHT_MODEL = "upright-int8"
"""The VectorUp the service runs: the int8 copy of ``upright`` (faster on CPU; model card)."""
LAYOUTS = ("NCHW", "NHWC")
PROJECTIONS = ("equirectangular", "perspective")
DEPTH_KINDS = ("depth", "inverse_depth", "disparity")
DISTANCES = ("ray", "planar")
INVARIANCES = ("none", "scale", "affine")
INTRINSICS_FORMS = ("matrix", "fov_deg", "focal_px")


@dataclass(frozen=True)
class IntrinsicsInput:
    """A second model input that tells a perspective model its camera: ``name`` and ``form``
    (``INTRINSICS_FORMS``: a 3 x 3 matrix in pixels, the horizontal field of view in degrees,
    or the focal length in pixels)."""

    name: str
    form: str


@dataclass(frozen=True)
class InputSpec:
    """Model input: tensor name, size in pixels, RGB normalisation (x / 255 - mean) / std,
    layout. ``height`` and ``width`` are None for a dynamic size, which ``size_for`` chooses:
    sides a multiple of ``multiple_of``, the longest at most ``longest_side``."""

    name: str
    height: int | None
    width: int | None
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    layout: str = "NCHW"
    multiple_of: int = 1
    longest_side: int | None = None
    intrinsics: IntrinsicsInput | None = None

    @property
    def fixed(self) -> bool:
        """Whether the model takes one size only (``height`` x ``width``)."""
        return self.height is not None and self.width is not None

    def size_for(self, wanted_hw: tuple[int, int]) -> tuple[int, int]:
        """The input size (height, width) for an image wanted at ``wanted_hw``: the fixed
        size, or ``wanted_hw`` shrunk (aspect kept) until its longest side is at most
        ``longest_side`` and each side rounded down to a multiple of ``multiple_of``."""
        if self.fixed:
            return int(self.height), int(self.width)
        height, width = wanted_hw
        if self.longest_side is not None and max(height, width) > self.longest_side:
            shrink = self.longest_side / max(height, width)
            height, width = height * shrink, width * shrink
        step = self.multiple_of
        return max(step, int(height) // step * step), max(step, int(width) // step * step)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "layout": self.layout,
            "mean": list(self.mean),
            "std": list(self.std),
        }
        if self.fixed:
            out.update(height=self.height, width=self.width)
        else:
            out["multiple_of"] = self.multiple_of
            if self.longest_side is not None:
                out["longest_side"] = self.longest_side
        if self.intrinsics is not None:
            out["intrinsics"] = {"name": self.intrinsics.name, "form": self.intrinsics.form}
        return out


@dataclass(frozen=True)
class ModelManifest:
    """A parsed manifest; ``path`` is the ONNX file it describes (resolved beside the JSON);
    ``projection``: what a depth model sees (``PROJECTIONS``)."""

    name: str
    task: str
    path: Path
    input: InputSpec
    output: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)
    projection: str = "equirectangular"

    def to_json(self) -> dict[str, Any]:
        """The manifest as served by ``GET /models``."""
        out = {
            "name": self.name,
            "task": self.task,
            "file": self.path.name,
            "input": self.input.to_json(),
            "output": self.output,
            **self.extra,
        }
        if self.task == "depth":
            out["projection"] = self.projection
        return out


@dataclass(frozen=True)
class ConfidenceOutput:
    """A depth model's optional confidence output: its tensor ``name`` and the ``min`` below
    which a pixel is left out (0 = invalid depth); confidences also weigh the views."""

    name: str
    min: float = 0.0


@dataclass(frozen=True)
class DepthOutput:
    """What a depth model's output means (module docstring): ``kind``, the ``distance`` it
    measures, its ``invariance``, ``metric``, the ``scale`` applied to it, the ``valid_range``
    and an optional ``confidence`` output; ``views``: test-time symmetries of an
    equirectangular model."""

    name: str | None
    kind: str
    distance: str = "ray"
    invariance: str = "scale"
    metric: bool = False
    scale: float = 1.0
    valid_range: tuple[float, float] = (0.0, math.inf)
    confidence: ConfidenceOutput | None = None
    views: int = 1

    @property
    def inverse(self) -> bool:
        """Whether the output falls with the distance (inverse depth, disparity)."""
        return self.kind != "depth"


def depth_output(manifest: ModelManifest) -> DepthOutput:
    """The ``DepthOutput`` of a depth manifest; ``ValueError`` naming the file for a field
    out of its choices or contradicting another."""
    spec = manifest.output
    where = f"model manifest {manifest.path.with_suffix('.json').name}"
    if manifest.task != "depth":
        raise ValueError(f"{manifest.path}: manifest task is {manifest.task!r}, not 'depth'")
    metric = bool(spec.get("metric", False))
    confidence = spec.get("confidence")
    low, high = spec.get("valid_range", [0.0, math.inf])
    try:
        out = DepthOutput(
            name=spec.get("name"),
            kind=str(spec.get("kind")),
            distance=str(spec.get("distance", "ray")),
            invariance=str(spec.get("invariance", "none" if metric else "scale")),
            metric=metric,
            scale=float(spec.get("scale", 1.0)),
            valid_range=(float(low), float(high)),
            confidence=None if confidence is None else ConfidenceOutput(**confidence),
            views=int(spec.get("views", 1)),
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: output is invalid: {exc!r}") from exc
    for value, choices, what in (
        (out.kind, DEPTH_KINDS, "output kind"),
        (out.distance, DISTANCES, "output distance"),
        (out.invariance, INVARIANCES, "output invariance"),
    ):
        if value not in choices:
            raise ValueError(f"{where}: {what} {value!r} is not one of {choices}")
    if out.metric and out.invariance != "none":
        raise ValueError(f"{where}: a metric output has invariance 'none'")
    if manifest.projection == "equirectangular" and out.distance != "ray":
        raise ValueError(f"{where}: an equirectangular output is a distance along the ray")
    if not out.scale > 0:
        raise ValueError(f"{where}: output scale must be positive")
    return out


def write_manifest(path: str | Path, manifest: dict[str, Any]) -> None:
    """Write a manifest's JSON (sorted keys, two-space indent); ``ValueError`` for a NaN or an
    infinity, which JSON cannot hold."""
    Path(path).write_text(json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False) + "\n")


def _input_spec(spec: dict[str, Any]) -> InputSpec:
    intrinsics = spec.get("intrinsics")
    height, width = spec.get("height"), spec.get("width")
    longest = spec.get("longest_side")
    return InputSpec(
        name=str(spec["name"]),
        height=None if height is None else int(height),
        width=None if width is None else int(width),
        mean=tuple(float(m) for m in spec["mean"]),
        std=tuple(float(s) for s in spec["std"]),
        layout=str(spec.get("layout", "NCHW")),
        multiple_of=int(spec.get("multiple_of", 1)),
        longest_side=None if longest is None else int(longest),
        intrinsics=None
        if intrinsics is None
        else IntrinsicsInput(str(intrinsics["name"]), str(intrinsics["form"])),
    )


def manifest_path(models_dir: str | Path, name: str) -> Path:
    """``<models_dir>/<name>.json``: the manifest of the model named ``name``."""
    return Path(models_dir) / f"{name}.json"


def load_manifest(path: str | Path) -> ModelManifest:
    """Read and check a manifest; ``ValueError`` naming the file for anything missing."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        manifest = ModelManifest(
            name=str(data["name"]),
            task=str(data["task"]),
            path=path.parent / data["file"],
            input=_input_spec(data["input"]),
            output=dict(data["output"]),
            extra={
                k: v
                for k, v in data.items()
                if k not in {"name", "task", "file", "input", "output", "projection"}
            },
            projection=str(data.get("projection", "equirectangular")),
        )
    except FileNotFoundError as exc:
        raise ValueError(f"model manifest not found: {path}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"model manifest {path} is invalid: {exc!r}") from exc
    spec = manifest.input
    if spec.layout not in LAYOUTS or len(spec.mean) != 3 or len(spec.std) != 3:
        raise ValueError(f"model manifest {path}: only NCHW or NHWC RGB inputs are supported")
    if manifest.projection not in PROJECTIONS:
        raise ValueError(f"model manifest {path}: projection must be one of {PROJECTIONS}")
    if (spec.height is None) != (spec.width is None) or spec.multiple_of < 1:
        raise ValueError(f"model manifest {path}: give height and width, or multiple_of")
    if not spec.fixed and manifest.task != "depth":
        raise ValueError(f"model manifest {path}: a {manifest.task} model needs a fixed size")
    if spec.intrinsics is not None and (
        spec.intrinsics.form not in INTRINSICS_FORMS or manifest.projection != "perspective"
    ):
        raise ValueError(
            f"model manifest {path}: intrinsics are for perspective models, form one of "
            f"{INTRINSICS_FORMS}"
        )
    return manifest
