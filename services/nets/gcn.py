"""Weighted GCN layer of the paper's eq. 1 on dense graphs (scenes have tens of objects).

The maths is the free function `gcn_norm`, so a test can check it against a hand computation; the
layer only adds the learnable Theta.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


def gcn_norm(weights: Tensor, add_self_loops: bool = True) -> Tensor:
    """Propagation matrix of eq. 1.

    weights: [*, N, N] with weights[j, i] = w_ji, the edge from j (trigger) to i (responder).
    Returns P: [*, N, N] with P[i, j] = a_ji / sqrt(d_j d_i), so that n' = P @ n, where
    a = w + I (the self loop of weight 1 that makes d_i = 1 + sum_j w_ji, Kipf & Welling's
    renormalisation) and d_i = sum_j a_ji (weighted in-degree). Without self loops a = w and
    d_i = sum_j w_ji (isolated nodes get d = 1 to avoid dividing by zero).
    """
    a = weights
    if add_self_loops:
        a = a + torch.eye(a.shape[-1], dtype=a.dtype, device=a.device)
    deg = a.sum(dim=-2)  # d_i = sum_j a_ji: column sums
    if not add_self_loops:
        deg = torch.where(deg > 0, deg, torch.ones_like(deg))
    inv_sqrt = deg.rsqrt()
    return inv_sqrt[..., :, None] * a.transpose(-1, -2) * inv_sqrt[..., None, :]


class GCNLayer(nn.Module):
    """n_i' = Theta * sum_j w_ji / sqrt(d_j d_i) * n_j (+ bias), d_i = 1 + sum_j w_ji.

    Args: in_channels, out_channels, bias (default True, added after propagation as in PyG),
    add_self_loops (default True).
    forward(x [B, N, in], weights [B, N, N]) -> [B, N, out]; or a precomputed `norm` from gcn_norm.
    """

    def __init__(self, in_channels: int, out_channels: int, bias: bool = True, add_self_loops: bool = True):
        super().__init__()
        self.theta = nn.Linear(in_channels, out_channels, bias=False)
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        self.add_self_loops = add_self_loops

    def forward(self, x: Tensor, weights: Tensor | None = None, norm: Tensor | None = None) -> Tensor:
        if norm is None:
            if weights is None:
                raise ValueError("GCNLayer needs weights or a precomputed norm")
            norm = gcn_norm(weights, self.add_self_loops)
        out = norm @ self.theta(x)
        return out if self.bias is None else out + self.bias
