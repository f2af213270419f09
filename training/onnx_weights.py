"""Trainable weights recovered from an exported ONNX file, so that a shipped model can be
fine-tuned when its checkpoint is gone.

The export folds every batch norm into the convolution before it: the file holds, per
convolution, ``W' = W * gamma / sigma`` and ``b' = beta - gamma * mu / sigma``. ``W``, ``gamma``
and the statistics cannot be told apart again, but an equivalent network can be rebuilt. Each
convolution gets ``c * W'``, ``c > 0`` per output channel chosen so that the channel's weight
norm is the one it has in a freshly built model (the pretrained encoder's, the decoder's
initialisation): the scale the recipe trains from, which sets how far an optimiser step moves
it. The batch norm after it gets statistics ``(0, 1)``, ``weight = sqrt(1 + eps) / c`` and
``bias = b'``: in eval mode exactly the file's ``W' x + b'``. Such a network has no batch-norm
statistics that training mode would find again, so it trains with its batch norms frozen
(``DepthNet(frozen_norms=True)``, ``train-depth --frozen-norms``), the convolutions and the
norms' affine parameters learning.

Convolutions are matched to the file's ``Conv`` nodes in the order the model calls them (the
export traces the same calls), shape by shape.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper
from torch import nn


def call_order(
    model: nn.Module, example: torch.Tensor
) -> list[tuple[nn.Conv2d, nn.modules.batchnorm._BatchNorm | None]]:
    """Every ``Conv2d`` call of ``model(example)`` in order, each with the batch norm the model
    calls next if that one takes the convolution's output, else None."""
    calls: list[tuple[nn.Module, torch.Tensor, torch.Tensor]] = []

    def record(module: nn.Module, inputs: tuple, output: torch.Tensor) -> None:
        calls.append((module, inputs[0], output))

    hooks = [
        m.register_forward_hook(record)
        for m in model.modules()
        if isinstance(m, nn.Conv2d | nn.modules.batchnorm._BatchNorm)
    ]
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            model(example)
    finally:
        for hook in hooks:
            hook.remove()
        model.train(was_training)
    pairs = []
    for index, (module, _, output) in enumerate(calls):
        if not isinstance(module, nn.Conv2d):
            continue
        following = calls[index + 1] if index + 1 < len(calls) else None
        takes_output = (
            following is not None
            and isinstance(following[0], nn.modules.batchnorm._BatchNorm)
            and following[1] is output
        )
        pairs.append((module, following[0] if takes_output else None))
    return pairs


def folded_convolutions(path: Path) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """(weight, bias or None) of every ``Conv`` node of the ONNX file, in graph order."""
    graph = onnx.load(str(path)).graph
    tensors = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    for node in graph.node:
        if node.op_type == "Constant":
            tensors[node.output[0]] = numpy_helper.to_array(node.attribute[0].t)
    out = []
    for node in graph.node:
        if node.op_type != "Conv":
            continue
        missing = [name for name in node.input[1:] if name and name not in tensors]
        if missing:
            raise ValueError(f"{path}: Conv {node.name} reads computed weights {missing}")
        bias = tensors[node.input[2]] if len(node.input) > 2 and node.input[2] else None
        out.append((tensors[node.input[1]], bias))
    return out


def load_folded(model: nn.Module, path: Path, example: torch.Tensor) -> int:
    """Set ``model``'s convolutions and batch norms from the ONNX file at ``path`` so that in
    eval mode it computes what the file computes; returns how many batch norms were folded.
    ``ValueError`` if the file's convolutions do not match the model's, call by call."""
    pairs = call_order(model, example)
    stored = folded_convolutions(path)
    if len(stored) != len(pairs):
        raise ValueError(f"{path}: {len(stored)} convolutions, the model calls {len(pairs)}")
    folded = 0
    with torch.no_grad():
        for index, ((conv, norm), (weight, bias)) in enumerate(zip(pairs, stored, strict=True)):
            if tuple(weight.shape) != tuple(conv.weight.shape):
                raise ValueError(
                    f"{path}: convolution {index} has shape {weight.shape}, "
                    f"the model's {tuple(conv.weight.shape)}"
                )
            w = torch.from_numpy(weight.astype(np.float32))
            b = torch.zeros(len(w)) if bias is None else torch.from_numpy(bias.astype(np.float32))
            if norm is None:
                if conv.bias is None and bool(torch.any(b != 0)):
                    raise ValueError(f"{path}: convolution {index} has a bias, the model none")
                conv.weight.copy_(w)
                if conv.bias is not None:
                    conv.bias.copy_(b)
                continue
            if conv.bias is not None:
                conv.bias.zero_()
            reference = conv.weight.flatten(1).norm(dim=1)
            stored_norm = w.flatten(1).norm(dim=1)
            scale = torch.where(stored_norm > 0, reference / stored_norm.clamp_min(1e-12), 1.0)
            conv.weight.copy_(w * scale.view(-1, 1, 1, 1))
            norm.running_mean.zero_()
            norm.running_var.fill_(1.0)
            norm.weight.copy_(torch.sqrt(torch.tensor(1.0 + norm.eps)) / scale)
            norm.bias.copy_(b)
            folded += 1
    return folded
