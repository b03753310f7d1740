"""Initial GCN edges of SR-Net, as configuration (the paper's edge-initialisation ablation).

Observed rows are always written in afterwards, as 0/1 and unscaled: an observation is a fact,
not a prior.
"""

from __future__ import annotations

import torch
from torch import Tensor

from services.nets.config import EDGE_INITS, NetConfig


def initial_edges(
    rb: Tensor, centres: Tensor, mode: str = "br_prior", gamma: float = 0.6, near_distance: float = 0.5
) -> Tensor:
    """Edges before any observation. rb: [*, N, N] binary prior, centres: [*, N, 3] metres -> [*, N, N].

    - "br_prior" (paper): w = max(gamma * r^b, gamma * 1[||c_i - c_j|| < near_distance])
    - "all_ones" (Abla-NoBinaryPrior): w = 1 for every ordered pair; gamma does not apply
    - "distance_only": w = gamma * 1[d < near_distance]
    - "prior_only": w = gamma * r^b
    gamma = 1.0 is the "no scaling" row of the ablation.
    """
    if mode not in EDGE_INITS:
        raise ValueError(f"edge init must be one of {EDGE_INITS}, got {mode!r}")
    if mode == "all_ones":
        return torch.ones_like(rb)
    near = (torch.cdist(centres, centres) < near_distance).to(rb.dtype)
    if mode == "distance_only":
        return gamma * near
    if mode == "prior_only":
        return gamma * rb
    return gamma * torch.maximum(rb, near)


def edges_from_config(rb: Tensor, centres: Tensor, config: NetConfig) -> Tensor:
    """initial_edges with the mode, gamma and distance of a NetConfig."""
    return initial_edges(rb, centres, config.edge_init, config.gamma, config.near_distance)


def write_observed_rows(edges: Tensor, row_mask: Tensor, rows: Tensor) -> Tensor:
    """Overwrite observed rows with observations.

    edges: [*, N, N], row_mask: [*, N] bool (row i observed), rows: [*, N, N] 0/1 (only the
    masked rows are read) -> [*, N, N].
    """
    return torch.where(row_mask[..., :, None], rows.to(edges.dtype), edges)
