"""ONNX export of trained models, with the manifest that ``service`` reads."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from service.evaluation.depth_metrics import METRIC_SCALE_RATIO
from service.inference.manifest import write_manifest
from service.inference.preprocess import IMAGENET_MEAN, IMAGENET_STD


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


UPRIGHT_OUTPUTS = {  # kind -> (manifest name, task, output name, output kind)
    "vector": ("vectorup", "upright", "upright", "unit_vector"),
    "angles": ("anglesup", "upright", "angles", "polar_azimuth_deg"),
    "axes": ("axisup", "upright_axis", "axes", "axis_probabilities"),
}
AXIS_NAMES = ["+x", "-x", "+y", "-y", "+z", "-z"]


def export_upright(model: torch.nn.Module, path: Path, hw: tuple[int, int], state: dict) -> None:
    """Export an ``UprightNet`` and write ``<path stem>.json`` beside it."""
    name, task, output, kind = UPRIGHT_OUTPUTS[model.kind]
    export_onnx(model, path, hw, output)
    output_spec = {
        "name": output,
        "kind": kind,
        "frame": "docs/conventions.md: x image centre, y left, z up",
    }
    if model.kind == "axes":
        output_spec["axes"] = AXIS_NAMES
    write_manifest(
        path.with_suffix(".json"),
        {
            "name": name,
            "task": task,
            "file": path.name,
            "input": input_spec(hw),
            "output": output_spec,
            "model_card": "UPRIGHT_MODEL_CARD.md",
            "training": _training_record(state, "best_selection_metric"),
        },
    )


def _training_record(state: dict, best_key: str) -> dict:
    """The manifest's ``training`` block: samples trained, the best checkpoint's figure and
    the samples at which it was reached (both null before any validation: JSON has no
    infinity)."""
    if not math.isfinite(state["best"]):  # never validated
        return {"samples": state["samples"], best_key: None, "best_at_samples": None}
    best_at = next(
        (r["samples"] for r in state.get("history", []) if state["best"] in r.values()), None
    )
    return {"samples": state["samples"], best_key: state["best"], "best_at_samples": best_at}


def export_depth(
    model: torch.nn.Module,
    path: Path,
    hw: tuple[int, int],
    state: dict,
    val_metrics: dict[str, float],
    scale: float = 1.0,
    views: int = 1,
) -> None:
    """Export a ``DepthNet`` (output ``depth``, metres along the ray) and its manifest.

    ``scale``: the manifest's factor from the network's output to metres. ``val_metrics``
    (``depth_metrics``, with ``scale`` applied) are the exported model's validation figures:
    ``metric`` is true only when its Abs Rel as it came is within ``METRIC_SCALE_RATIO`` of the
    median-scaled one; ``views``: the test-time views the service runs (the validation figures
    are of one view). ``state["exported"]`` says which checkpoint it is (best or last), and
    ``state["combined_from"]`` (``training.weight_average``) the checkpoints it averages."""
    unscaled, scaled = val_metrics["abs_rel_unscaled"], val_metrics["abs_rel"]
    metric = unscaled <= METRIC_SCALE_RATIO * scaled
    unit = "metres along the ray" if metric else "relative distance along the ray (about metres)"
    export_onnx(model, path, hw, "depth")
    write_manifest(
        path.with_suffix(".json"),
        {
            "name": "upright360-depth",
            "task": "depth",
            "file": path.name,
            "projection": "equirectangular",
            "input": input_spec(hw),
            "output": {
                "name": "depth",
                "kind": "depth",
                "distance": "ray",
                "invariance": "none" if metric else "scale",
                "metric": metric,
                "unit": unit,
                "valid_range": [0.1, 50.0],
                "scale": scale,
                "views": views,
            },
            "model_card": "DEPTH_MODEL_CARD.md",
            "training": {
                **_training_record(state, "best_val_abs_rel"),
                "exported": state.get("exported", "best"),
                "val_abs_rel": scaled,
                "val_abs_rel_unscaled": unscaled,
                **({"combined_from": state["combined_from"]} if "combined_from" in state else {}),
            },
        },
    )
