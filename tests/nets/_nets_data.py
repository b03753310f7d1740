"""Tiny synthetic clouds and BatchNorm statistics shared by the network tests (and the model's)."""

from __future__ import annotations

import numpy as np
import torch


def cloud(kind: int, n_points: int, rng: np.random.Generator) -> np.ndarray:
    """A unit-sized, zero-centred cloud [n_points, 3]: 0 sphere, 1 flat disc, 2 rod."""
    if kind == 0:
        p = rng.normal(size=(n_points, 3))
        p /= np.linalg.norm(p, axis=1, keepdims=True)
    elif kind == 1:
        r, t = np.sqrt(rng.uniform(size=n_points)), rng.uniform(0, 2 * np.pi, n_points)
        p = np.stack([r * np.cos(t), r * np.sin(t), rng.normal(scale=0.02, size=n_points)], 1)
    else:
        p = np.stack([rng.uniform(-1, 1, n_points), *(rng.normal(scale=0.03, size=(2, n_points)))], 1)
    return (0.5 * p).astype(np.float32)


def randomise_bn(module: torch.nn.Module, seed: int = 0) -> None:
    """Give every BatchNorm non-trivial statistics and affine terms, so folding them is tested."""
    g = torch.Generator().manual_seed(seed)
    for m in module.modules():
        if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
            c = m.num_features
            m.running_mean.copy_(torch.randn(c, generator=g) * 0.1)
            m.running_var.copy_(torch.rand(c, generator=g) + 0.5)
            with torch.no_grad():
                m.weight.copy_(torch.rand(c, generator=g) + 0.5)
                m.bias.copy_(torch.randn(c, generator=g) * 0.1)
