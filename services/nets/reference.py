"""A straightforward eager PointNet++ port, kept only as the bench's baseline and a test oracle.

Sampling and grouping on the fly in every forward, in torch ops (nets/reference_sampling.py),
[B, C, K, S] tensors through 1x1 Conv2d + BatchNorm2d, float32: the way the usual pure-PyTorch
ports are written. Built from (and equal in function to) a PointNet2Encoder. Never used for serving.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from services.nets.config import NetConfig
from services.nets.pointnet2 import PointNet2Encoder, SetAbstraction, index_points
from services.nets.reference_sampling import ball_query, farthest_point_sample


class ReferenceSA(nn.Module):
    """xyz [B, N, 3], points [B, N, C] -> new_xyz [B, S, 3], new_points [B, S, C_out]."""

    def __init__(self, npoint: int, radius: float, nsample: int, in_channels: int, widths: tuple[int, ...]):
        super().__init__()
        self.npoint, self.radius, self.nsample = npoint, radius, nsample
        chans = (in_channels + 3, *widths)
        self.convs = nn.ModuleList(nn.Conv2d(a, b, 1) for a, b in zip(chans[:-1], chans[1:], strict=True))
        self.bns = nn.ModuleList(nn.BatchNorm2d(w) for w in widths)

    def forward(self, xyz: Tensor, points: Tensor) -> tuple[Tensor, Tensor]:
        new_xyz = index_points(xyz, farthest_point_sample(xyz, self.npoint))  # [B, S, 3]
        idx = ball_query(self.radius, self.nsample, xyz, new_xyz)  # [B, S, K]
        grouped_xyz = index_points(xyz, idx) - new_xyz[:, :, None]
        grouped = torch.cat([grouped_xyz, index_points(points, idx)], dim=-1)  # [B, S, K, 3 + C]
        x = grouped.permute(0, 3, 2, 1)  # [B, 3 + C, K, S]
        for conv, bn in zip(self.convs, self.bns, strict=True):
            x = torch.relu(bn(conv(x)))
        return new_xyz, torch.max(x, 2)[0].transpose(1, 2)


class ReferenceEncoder(nn.Module):
    """xyz [B, N, 3] -> [B, feat_dim]; same function as PointNet2Encoder."""

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        levels, in_ch = [], 3
        for npoint, radius, widths in zip(config.sa_npoints, config.sa_radii, config.sa_mlps, strict=True):
            levels.append(ReferenceSA(npoint, radius, config.sa_nsample, in_ch, widths))
            in_ch = widths[-1]
        self.sa = nn.ModuleList(levels)
        self.head = nn.Linear(in_ch, config.feat_dim)
        self.head_bn = nn.BatchNorm1d(config.feat_dim)

    @classmethod
    def from_encoder(cls, enc: PointNet2Encoder) -> ReferenceEncoder:
        """Copy an encoder's weights (Linear [O, I] -> Conv2d [O, I, 1, 1]) and BN statistics."""
        ref = cls(enc.config)
        with torch.no_grad():
            for rsa, sa in zip(ref.sa, enc.sa, strict=True):
                assert isinstance(rsa, ReferenceSA) and isinstance(sa, SetAbstraction)
                for conv, lin in zip(rsa.convs, [sa.first, *sa.rest], strict=True):
                    conv.load_state_dict({"weight": lin.weight[:, :, None, None], "bias": lin.bias})
                for rbn, bn in zip(rsa.bns, sa.bns, strict=True):
                    rbn.load_state_dict(bn.state_dict())
            ref.head.load_state_dict(enc.head.state_dict())
            ref.head_bn.load_state_dict(enc.head_bn.state_dict())
        return ref.train(enc.training)

    def forward(self, xyz: Tensor) -> Tensor:
        l_xyz, l_points = xyz, xyz
        for sa in self.sa:
            l_xyz, l_points = sa(l_xyz, l_points)
        return torch.relu(self.head_bn(self.head(l_points.max(dim=1)[0])))
