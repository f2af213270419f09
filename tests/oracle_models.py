"""Oracle depth models: ONNX graphs, built here with the onnx helper API, that read the true
distance from a depth-coded image, for exact tests of the depth adapters without a pretrained
network (tests and bench; never shipped in models/).

The depth-coded image's colour is the distance along each pixel's ray: log distance from
``LOG_NEAR`` to ``LOG_FAR`` is a code c in [0, 3] written as a thermometer over R, G and B
(c = (R + G + B) / 255), so that interpolating the image interpolates the code (765 levels, a
step of 0.6% in distance). An oracle decodes the distance of every pixel; a perspective
oracle turns it into planar depth z (distance times the cosine to the optical axis, from the
field of view it is given as a second input, the manifest's intrinsics); it answers that, or
its inverse, times (1 + noise * n), n a deterministic pseudo-random normal field (Box-Muller of
two hashes of the pixel's position and code: standard deviation 1), and for an affine oracle
times a scale in [0.5, 2] plus a shift of up to 20% of the view's range, both drawn from the
view's mean code: every view its own, and the graph stateless.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper

LOG_NEAR, LOG_FAR = math.log(0.25), math.log(32.0)
CODE_LEVELS = 765


def encode_depth(depth: np.ndarray) -> np.ndarray:
    """(H, W) distances in metres -> (H, W, 3) uint8 depth-coded RGB (module docstring);
    distances outside 0.25-32 m are clipped."""
    with np.errstate(divide="ignore"):
        code = (np.log(np.maximum(depth, 1e-6)) - LOG_NEAR) / (LOG_FAR - LOG_NEAR)
    level = np.clip(code, 0.0, 1.0) * CODE_LEVELS
    channels = [np.clip(level - 255.0 * k, 0.0, 255.0) for k in range(3)]
    return np.rint(np.stack(channels, axis=-1)).astype(np.uint8)


def decode_depth(rgb: np.ndarray) -> np.ndarray:
    """The distances of a depth-coded image (``encode_depth``'s inverse, up to its step)."""
    code = rgb.astype(np.float64).sum(axis=-1) / CODE_LEVELS
    return np.exp(LOG_NEAR + code * (LOG_FAR - LOG_NEAR))


class _Graph:
    """A small builder of ONNX nodes with generated names."""

    def __init__(self) -> None:
        self.nodes: list = []
        self.inits: list = []
        self.count = 0

    def const(self, value: float | list[int], dtype=TensorProto.FLOAT) -> str:
        name = f"c{len(self.inits)}"
        values = value if isinstance(value, list) else [value]
        dims = [len(values)] if isinstance(value, list) else []
        self.inits.append(helper.make_tensor(name, dtype, dims, values))
        return name

    def op(self, kind: str, *inputs: str, **attributes: object) -> str:
        self.count += 1
        name = f"t{self.count}"
        self.nodes.append(helper.make_node(kind, list(inputs), [name], **attributes))
        return name

    def frac(self, x: str) -> str:
        return self.op("Sub", x, self.op("Floor", x))

    def hash(self, x: str, multiplier: float) -> str:
        """A pseudo-random number in [0, 1) of ``x``: frac(sin(x) * multiplier)."""
        return self.frac(self.op("Mul", self.op("Sin", x), self.const(multiplier)))


def _build(distance_of: str, affine: bool, inverse: bool, noise: float) -> onnx.ModelProto:
    """The oracle graph: ``distance_of`` ``ray`` (an equirectangular oracle) or ``planar``."""
    g = _Graph()
    image = helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, "H", "W"])
    inputs = [image]
    code = g.op("ReduceSum", "image", g.const([1], TensorProto.INT64), keepdims=1)  # (N,1,H,W)
    log = g.op("Add", g.const(LOG_NEAR), g.op("Mul", code, g.const((LOG_FAR - LOG_NEAR) / 3)))
    distance = g.op("Exp", log)
    shape = g.op("Cast", g.op("Shape", "image"), to=TensorProto.FLOAT)
    height = g.op("Gather", shape, g.const([2], TensorProto.INT64), axis=0)
    width = g.op("Gather", shape, g.const([3], TensorProto.INT64), axis=0)
    one = g.const(1.0)
    rows = g.op("Range", g.const(0.0), g.op("Squeeze", height), one)
    columns = g.op("Range", g.const(0.0), g.op("Squeeze", width), one)
    row = g.op("Reshape", rows, g.const([1, 1, -1, 1], TensorProto.INT64))
    column = g.op("Reshape", columns, g.const([1, 1, 1, -1], TensorProto.INT64))
    value = distance
    if distance_of == "planar":
        inputs.append(helper.make_tensor_value_info("fov_deg", TensorProto.FLOAT, ["N", 1]))
        half = g.op("Mul", "fov_deg", g.const(math.pi / 360.0))
        focal = g.op("Div", g.op("Mul", width, g.const(0.5)), g.op("Tan", half))  # (N, 1)
        focal = g.op("Reshape", focal, g.const([-1, 1, 1, 1], TensorProto.INT64))
        du = g.op("Sub", column, g.op("Mul", g.op("Sub", width, one), g.const(0.5)))
        dv = g.op("Sub", row, g.op("Mul", g.op("Sub", height, one), g.const(0.5)))
        radius = g.op(
            "Add", g.op("Mul", focal, focal), g.op("Add", g.op("Mul", du, du), g.op("Mul", dv, dv))
        )
        value = g.op("Mul", distance, g.op("Div", focal, g.op("Sqrt", radius)))  # planar z
    if inverse:
        value = g.op("Reciprocal", value)
    seed = g.op(
        "Add",
        g.op("Add", g.op("Mul", column, g.const(12.9898)), g.op("Mul", row, g.const(78.233))),
        g.op("Mul", code, g.const(437.585)),
    )
    # a normal deviate by Box-Muller from two hashes of the pixel in (0, 1]
    first = g.op("Sub", one, g.hash(seed, 43758.5453))
    second = g.hash(g.op("Add", seed, g.const(1.618)), 24634.6345)
    radius = g.op("Sqrt", g.op("Mul", g.op("Log", first), g.const(-2.0)))
    normal = g.op("Mul", radius, g.op("Cos", g.op("Mul", second, g.const(2.0 * math.pi))))
    value = g.op("Mul", value, g.op("Add", one, g.op("Mul", normal, g.const(noise))))
    if affine:
        axes = g.const([1, 2, 3], TensorProto.INT64)
        mean = g.op("ReduceMean", code, axes, keepdims=1)
        draw_scale = g.hash(g.op("Mul", mean, g.const(9127.13)), 43758.5453)
        draw_shift = g.hash(g.op("Add", g.op("Mul", mean, g.const(5171.37)), g.const(1.7)), 24634.6)
        scale = g.op(
            "Exp", g.op("Mul", g.op("Sub", draw_scale, g.const(0.5)), g.const(math.log(4)))
        )
        span = g.op(
            "Sub",
            g.op("ReduceMax", value, axes, keepdims=1),
            g.op("ReduceMin", value, axes, keepdims=1),
        )
        signed = g.op("Sub", g.op("Mul", draw_shift, g.const(2.0)), one)  # in [-1, 1)
        shift = g.op("Mul", g.op("Mul", signed, span), g.const(0.2))
        value = g.op("Add", g.op("Mul", value, scale), shift)
    g.nodes.append(helper.make_node("Identity", [value], ["output"]))
    output = helper.make_tensor_value_info("output", TensorProto.FLOAT, ["N", 1, "H", "W"])
    graph = helper.make_graph(g.nodes, "oracle", inputs, [output], g.inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 9
    onnx.checker.check_model(model)
    return model


def oracle_model(
    folder: Path,
    name: str,
    projection: str = "perspective",
    affine: bool = True,
    noise: float = 0.01,
) -> Path:
    """Write an oracle ONNX graph and its manifest into ``folder``; returns the manifest.

    ``projection`` perspective: planar inverse depth with an affine invariance (``affine``),
    or planar depth in metres (not ``affine``: a metric model); equirectangular: inverse
    distance along the ray, affine. Inputs of any size (even sides up to 1024 pixels).
    """
    perspective = projection == "perspective"
    inverse = affine
    model = _build("planar" if perspective else "ray", affine, inverse, noise)
    onnx.save(model, folder / f"{name}.onnx")
    spec = {
        "name": "image",
        "layout": "NCHW",
        "mean": [0.0, 0.0, 0.0],
        "std": [1.0, 1.0, 1.0],
        "multiple_of": 2,
        "longest_side": 1024,
    }
    if perspective:
        spec["intrinsics"] = {"name": "fov_deg", "form": "fov_deg"}
    output = {
        "name": "output",
        "kind": "inverse_depth" if inverse else "depth",
        "distance": "planar" if perspective else "ray",
        "invariance": "affine" if affine else "none",
        "metric": not affine,
    }
    if not affine:
        output["valid_range"] = [0.05, 100.0]
    manifest = {
        "name": name,
        "task": "depth",
        "file": f"{name}.onnx",
        "projection": projection,
        "input": spec,
        "output": output,
    }
    path = folder / f"{name}.json"
    path.write_text(json.dumps(manifest, indent=2))
    return path
