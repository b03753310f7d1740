"""BR-Prior-Net: the shared PointNet++ encoder and the pair head on [f_i, f_j, 1(i == j)].

A scene prior needs N encodings and N^2 cheap head evaluations, never 2 N^2 encodings.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from services.nets.config import NetConfig
from services.nets.pointnet2 import Neighbourhoods, PointNet2Encoder, bn_last

LEAKY_SLOPE = 0.1


def head_activation(name: str) -> nn.Module:
    """The activation of a pair head (NetConfig.head_activation)."""
    return nn.LeakyReLU(LEAKY_SLOPE) if name == "leaky_relu" else nn.ReLU()


class PairHead(nn.Module):
    """[f_i, f_j, 1(i == j)] (2F + 1) -> 64 -> 16 -> 4 -> 1 logit, BN + ReLU (or leaky) between.

    forward(f_i [P, F], f_j [P, F], same [P]) -> logits [P]
    all_pairs(feats [N, F]) -> logits [N, N], entry (i, j) for trigger i and responder j.
    The "same object" bit is what lets self-relations (a microwave's button opens its door) be learnt.
    """

    def __init__(self, feat_dim: int, hidden: tuple[int, ...], activation: str = "relu") -> None:
        super().__init__()
        self.feat_dim = feat_dim
        self.act = head_activation(activation)
        self.first = nn.Linear(2 * feat_dim + 1, hidden[0])
        self.rest = nn.ModuleList(nn.Linear(a, b) for a, b in zip(hidden[:-1], hidden[1:], strict=True))
        self.bns = nn.ModuleList(nn.BatchNorm1d(w) for w in hidden)
        self.out = nn.Linear(hidden[-1], 1)

    def _tail(self, h: Tensor) -> Tensor:
        """h: [..., hidden[0]] pre-BN first-layer output -> logits [...]."""
        h = self.act(bn_last(self.bns[0], h))
        for lin, bn in zip(self.rest, self.bns[1:], strict=True):
            h = self.act(bn_last(bn, lin(h)))
        return self.out(h).squeeze(-1)

    def forward(self, f_i: Tensor, f_j: Tensor, same: Tensor) -> Tensor:
        x = torch.cat([f_i, f_j, same.to(f_i.dtype)[:, None]], dim=-1)
        return self._tail(self.first(x))

    def all_pairs(self, feats: Tensor) -> Tensor:
        # The first layer is linear in (f_i, f_j, same): W_a f_i + W_b f_j + w_s 1(i == j) + b, so it
        # costs 2N feature products instead of N^2.
        f = self.feat_dim
        w = self.first.weight
        a = feats @ w[:, :f].T + self.first.bias  # [N, H]
        b = feats @ w[:, f : 2 * f].T  # [N, H]
        eye = torch.eye(feats.shape[0], dtype=feats.dtype)
        h = a[:, None, :] + b[None, :, :] + eye[:, :, None] * w[:, 2 * f]
        return self._tail(h)


class BRPriorNet(nn.Module):
    """Encoder + pair head.

    encode(xyz [N, P, 3], nbhd) -> feats [N, F]; pairs(feats) -> logits [N, N];
    forward(xyz, nbhd) -> logits [N, N] for all ordered pairs of one scene's objects.
    """

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = PointNet2Encoder(config)
        self.head = PairHead(config.feat_dim, config.pair_hidden, config.head_activation)

    def encode(self, xyz: Tensor, nbhd: Neighbourhoods | None = None) -> Tensor:
        return self.encoder(xyz, nbhd)

    def pairs(self, feats: Tensor) -> Tensor:
        return self.head.all_pairs(feats)

    def forward(self, xyz: Tensor, nbhd: Neighbourhoods | None = None) -> Tensor:
        return self.pairs(self.encode(xyz, nbhd))
