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
from +x towards +y. Depth output kinds: ``depth`` (metres along the ray, or relative),
``inverse_depth``, ``disparity``; ``metric`` true/false; ``valid_range`` [min, max].
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
"""The models folder shipped with the package (manifests beside their ONNX files)."""
DEFAULT_UPRIGHT_MODEL = "upright-int8"
"""The VectorUp the service runs: the int8 copy of ``upright`` (faster on CPU; model card)."""


@dataclass(frozen=True)
class InputSpec:
    """Model input: tensor name, size in pixels, RGB normalisation (x / 255 - mean) / std."""

    name: str
    height: int
    width: int
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    layout: str = "NCHW"


@dataclass(frozen=True)
class ModelManifest:
    """A parsed manifest; ``path`` is the ONNX file it describes (resolved beside the JSON)."""

    name: str
    task: str
    path: Path
    input: InputSpec
    output: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The manifest as served by ``GET /models``."""
        return {
            "name": self.name,
            "task": self.task,
            "file": self.path.name,
            "input": {
                "name": self.input.name,
                "height": self.input.height,
                "width": self.input.width,
                "layout": self.input.layout,
                "mean": list(self.input.mean),
                "std": list(self.input.std),
            },
            "output": self.output,
            **self.extra,
        }


def write_manifest(path: str | Path, manifest: dict[str, Any]) -> None:
    """Write a manifest's JSON (sorted keys, two-space indent); ``ValueError`` for a NaN or an
    infinity, which JSON cannot hold."""
    Path(path).write_text(json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False) + "\n")


def load_manifest(path: str | Path) -> ModelManifest:
    """Read and check a manifest; ``ValueError`` naming the file for anything missing."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        spec = data["input"]
        manifest = ModelManifest(
            name=str(data["name"]),
            task=str(data["task"]),
            path=path.parent / data["file"],
            input=InputSpec(
                name=str(spec["name"]),
                height=int(spec["height"]),
                width=int(spec["width"]),
                mean=tuple(float(m) for m in spec["mean"]),
                std=tuple(float(s) for s in spec["std"]),
                layout=str(spec.get("layout", "NCHW")),
            ),
            output=dict(data["output"]),
            extra={
                k: v
                for k, v in data.items()
                if k not in {"name", "task", "file", "input", "output"}
            },
        )
    except FileNotFoundError as exc:
        raise ValueError(f"model manifest not found: {path}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"model manifest {path} is invalid: {exc!r}") from exc
    if manifest.input.layout != "NCHW" or len(manifest.input.mean) != 3:
        raise ValueError(f"model manifest {path}: only NCHW RGB inputs are supported")
    return manifest
