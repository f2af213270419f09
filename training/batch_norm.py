"""Batch-norm statistics re-estimated from training batches before a model is evaluated.

During training every batch norm keeps a running mean and variance with momentum 0.1, so at
the end they follow the last few small batches, not the data; evaluated with them, a model
does worse than its weights allow. ``reestimate`` replaces them by the average over many
batches of training inputs (each batch's statistics equally weighted), computed without
gradients. Batch norms a model keeps frozen in training mode (``LiteEncoder``'s first
blocks, with their ImageNet statistics) are left as they are.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from torch import nn


def reestimate(model: nn.Module, batches: Iterable[torch.Tensor]) -> int:
    """Running statistics of every batch norm that trains in ``model.train()`` mode set to the
    average over ``batches`` (model inputs); returns how many were re-estimated. The model is
    left in eval mode with its momenta as they were."""
    model.train()
    norms = [
        m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm) and m.training
    ]
    momenta = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the batches
    with torch.no_grad():
        for x in batches:
            model(x)
    for m, momentum in zip(norms, momenta, strict=True):
        m.momentum = momentum
    model.eval()
    return len(norms)
