"""ONNX export of trained models, with the manifest that ``service`` reads."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from service.manifest import write_manifest
from service.preprocess import IMAGENET_MEAN, IMAGENET_STD


def export_onnx(model: torch.nn.Module, path: Path, hw: tuple[int, int], output: str) -> None:
    """Export ``model`` (float32 NCHW input ``image``) as one ONNX file with a dynamic batch."""
    model.eval()
    example = torch.zeros(1, 3, *hw)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        model,
        (example,),
        str(path),
        input_names=["image"],
        output_names=[output],
        dynamic_axes={"image": {0: "batch"}, output: {0: "batch"}},
        opset_version=17,
        dynamo=False,
    )


def input_spec(hw: tuple[int, int]) -> dict[str, Any]:
    """The manifest's ``input`` block for an ImageNet-normalised RGB NCHW input."""
    return {
        "name": "image",
        "height": hw[0],
        "width": hw[1],
        "layout": "NCHW",
        "mean": list(IMAGENET_MEAN),
        "std": list(IMAGENET_STD),
    }


def export_upright(model: torch.nn.Module, path: Path, hw: tuple[int, int], state: dict) -> None:
    """Export an ``UprightNet`` and write ``<path stem>.json`` beside it."""
    vector = model.kind == "vector"
    output = "upright" if vector else "angles"
    export_onnx(model, path, hw, output)
    write_manifest(
        path.with_suffix(".json"),
        {
            "name": "vectorup" if vector else "anglesup",
            "task": "upright",
            "file": path.name,
            "input": input_spec(hw),
            "output": {
                "name": output,
                "kind": "unit_vector" if vector else "polar_azimuth_deg",
                "frame": "CONVENTIONS.md: x image centre, y left, z up",
            },
            "model_card": "UPRIGHT_MODEL_CARD.md",
            "training": {
                "samples": state["samples"],
                "best_val_mean_deg": state["best"],
            },
        },
    )


def export_depth(model: torch.nn.Module, path: Path, hw: tuple[int, int], state: dict) -> None:
    """Export a ``DepthNet`` (output ``depth``, metres along the ray) and its manifest."""
    export_onnx(model, path, hw, "depth")
    write_manifest(
        path.with_suffix(".json"),
        {
            "name": "upright360-depth",
            "task": "depth",
            "file": path.name,
            "input": input_spec(hw),
            "output": {
                "name": "depth",
                "kind": "depth",
                "metric": True,
                "unit": "metres along the ray",
                "valid_range": [0.1, 50.0],
                "scale": 1.0,
            },
            "model_card": "DEPTH_MODEL_CARD.md",
            "training": {"samples": state["samples"], "best_val_abs_rel": state["best"]},
        },
    )
