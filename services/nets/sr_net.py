"""SR-Net: one set of weights used as SR-Prior-Net (no observed rows) and SR-Posterior-Net
(observed rows written into the edges). It takes encoder features, never point clouds.

No BatchNorm here: SR trains one scene per step, where batch statistics would be meaningless.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from services.nets.br_prior import head_activation
from services.nets.config import NetConfig
from services.nets.gcn import GCNLayer, gcn_norm


def mlp(widths: tuple[int, ...], last_relu: bool, activation: str = "relu") -> nn.Sequential:
    """Linear layers widths[0] -> ... -> widths[-1] with ReLU (or `activation`) between, and after
    the last if asked."""
    layers: list[nn.Module] = []
    for k, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if last_relu or k < len(widths) - 2:
            layers.append(head_activation(activation))
    return nn.Sequential(*layers)


class SRNet(nn.Module):
    """Node embedding (self branch || 3-layer GCN) and pair decoder on [z_i, z_j, w_ij].

    forward(feats [B, N, F], centres [B, N, 3], scales [B, N], edges [B, N, N]) -> logits [B, N, N]
    Node feature: n_i = f_i + MLP([c_i - mean_k c_k, s_i]) (the scene context, translation-free).
    z_i = [self_mlp(n_i) (16), gcn^3(n, edges)_i (16)] (32); r_ij = sigmoid(dec([z_i, z_j, w_ij])).
    """

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        f = config.feat_dim
        self.context = mlp((4, config.context_hidden, f), last_relu=False)
        self.self_branch = mlp((f, *config.sr_self), last_relu=False)
        widths = (f, *config.sr_gcn)
        self.gcn = nn.ModuleList(GCNLayer(a, b) for a, b in zip(widths[:-1], widths[1:], strict=True))
        z = config.z_dim
        self.dec_first = nn.Linear(2 * z + 1, config.sr_decoder[0])
        self.dec_act = head_activation(config.head_activation)
        self.dec_rest = mlp((*config.sr_decoder, 1), last_relu=False, activation=config.head_activation)

    def embed(self, feats: Tensor, centres: Tensor, scales: Tensor, edges: Tensor) -> Tensor:
        """-> z: [B, N, z_dim]."""
        ctx = torch.cat([centres - centres.mean(dim=-2, keepdim=True), scales[..., None]], dim=-1)
        n = feats + self.context(ctx)
        norm = gcn_norm(edges)
        h = n
        for k, layer in enumerate(self.gcn):
            h = layer(h, norm=norm)
            if k < len(self.gcn) - 1:
                h = torch.relu(h)
        return torch.cat([self.self_branch(n), h], dim=-1)

    def decode(self, z: Tensor, edges: Tensor) -> Tensor:
        """z: [B, N, Z], edges: [B, N, N] -> logits [B, N, N] over all ordered pairs."""
        # First decoder layer split as W_a z_i + W_b z_j + w_e w_ij: 2N products instead of N^2.
        zd = z.shape[-1]
        w = self.dec_first.weight
        a = z @ w[:, :zd].T + self.dec_first.bias
        b = z @ w[:, zd : 2 * zd].T
        h = a[..., :, None, :] + b[..., None, :, :] + edges[..., None] * w[:, 2 * zd]
        return self.dec_rest(self.dec_act(h)).squeeze(-1)

    def forward(self, feats: Tensor, centres: Tensor, scales: Tensor, edges: Tensor) -> Tensor:
        return self.decode(self.embed(feats, centres, scales, edges), edges)
