"""PointNet++ (single-scale grouping) object encoder in PyTorch; CPU first.

Sampling and grouping depend only on the cloud, never on weights: they are free functions whose
result (`Neighbourhoods`) is computed once per cloud and reused by every training epoch and by the
fast inference path (nets/fast.py). Their sequential loops are the one compiled part of the system
(nets/_sampling.c, built by `pip install`); layers are torch, channels-last ([..., C]) with nn.Linear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from services.nets.config import NetConfig

try:
    from services.nets import _sampling  # type: ignore[attr-defined]
except ImportError as exc:  # a source tree used without `pip install`, which compiles it
    raise ImportError("the sampling kernel services/nets/_sampling.c is not built: run `make setup`") from exc


def farthest_point_sample(xyz: Tensor, npoint: int, simd: bool = True) -> Tensor:
    """Farthest point sampling.

    xyz: [B, N, 3] -> idx: [B, npoint] (long), indices into N.
    Starts at the point farthest from the centroid (not at index 0) so that the sample, and with
    it the encoder, does not depend on the order of the points. The loop is the C kernel's
    (nets/_sampling.c); it equals the torch formulation (nets/reference_sampling.py) bit for bit.
    simd=False runs the kernel's portable loop, as on a CPU without AVX2 (the tests check both).
    """
    xyz = xyz.detach().float().contiguous()
    b, n, _ = xyz.shape
    far = (xyz - xyz.mean(1, keepdim=True)).square().sum(-1).argmax(-1)
    idx = torch.empty(b, npoint, dtype=torch.long)
    _sampling.fps(xyz.numpy(), far.numpy(), idx.numpy(), b, n, npoint, simd)
    return idx


def priority_order(xyz: Tensor) -> Tensor:
    """xyz: [B, N, 3] -> [B, N] a pseudo-random permutation that depends only on the coordinates.

    A 64-bit hash of each point's float bits: the same cloud in any point order gets the same
    ranking of its points, so "the first K in this order" is an order-free random subset.
    """
    bits = xyz.contiguous().view(torch.int32).long()
    key = (bits[..., 0] * 73856093) ^ (bits[..., 1] * 19349663) ^ (bits[..., 2] * 83492791)
    key = (key ^ (key >> 29)) * -7046029254386353131  # 64-bit mix (wraps), spreads nearby keys
    # numpy sorts int64 keys ~4x faster than torch. Only equal keys (identical points, which are
    # interchangeable) could come out in another order; no two points of any benchmark cloud share one
    # (checked once over all 59,795).
    return torch.from_numpy(np.argsort((key ^ (key >> 32)).numpy(), axis=1))


def ball_query(radius: float, nsample: int, xyz: Tensor, new_xyz: Tensor, simd: bool = True) -> Tensor:
    """PointNet++ ball query: the first `nsample` points within `radius` of each centre.

    xyz: [B, N, 3], new_xyz: [B, S, 3] -> idx: [B, S, nsample] (long) into N.
    "First" is in priority_order, not in index order (the original op), so the grouping does not
    depend on the order of the points; with shuffled clouds both are a random subset of the ball.
    Slots beyond the points inside the ball repeat the first one (max pooling ignores repeats); an
    empty ball (a centre that is not a point of xyz) gets the top-priority point.
    Inside the ball as c.p - |p|^2 / 2 >= (|c|^2 - r^2) / 2, the form the torch formulation
    computes with one matmul (nets/reference_sampling.py); the C kernel (nets/_sampling.c) scans
    each ball's points in priority order and stops at the nsample-th, with the same arithmetic.
    simd as in farthest_point_sample.
    """
    b, n, _ = xyz.shape
    s = new_xyz.shape[1]
    xyz, new_xyz = xyz.detach().float().contiguous(), new_xyz.detach().float().contiguous()
    order = priority_order(xyz)
    pw = (-0.5 * xyz.square().sum(-1)).contiguous()  # [B, N]; the kernel takes it in priority order
    thresh = (0.5 * (new_xyz.square().sum(-1) - radius * radius)).contiguous()  # [B, S]
    idx = torch.empty(b, s, nsample, dtype=torch.long)
    _sampling.ball_query(
        xyz.numpy(), order.numpy(), pw.numpy(), new_xyz.numpy(), thresh.numpy(), idx.numpy(), b, n, s, nsample, simd
    )
    return idx


def index_points(points: Tensor, idx: Tensor) -> Tensor:
    """Gather per-batch rows. points: [B, N, C], idx: [B, *S] (long) -> [B, *S, C]."""
    b, n, c = points.shape
    offset = (torch.arange(b, device=idx.device) * n).view(b, *([1] * (idx.dim() - 1)))
    flat = (idx + offset).reshape(-1)
    return points.reshape(b * n, c).index_select(0, flat).view(*idx.shape, c)


@dataclass
class Neighbourhoods:
    """Per-level sampling and grouping of a batch of clouds (weights-free, cacheable).

    centres[l]: [B, S_l] indices of level l's centres among level l-1's points.
    groups[l]:  [B, S_l, K] indices of each centre's neighbours among level l-1's points.
    Stored as int32 to halve the memory of a training cache; `long()` before use.
    """

    centres: list[Tensor]
    groups: list[Tensor]

    def select(self, rows: Tensor) -> Neighbourhoods:
        """Sub-batch by object rows: [R] long."""
        return Neighbourhoods([c[rows] for c in self.centres], [g[rows] for g in self.groups])

    def long(self) -> Neighbourhoods:
        return Neighbourhoods([c.long() for c in self.centres], [g.long() for g in self.groups])

    @staticmethod
    def cat(parts: list[Neighbourhoods]) -> Neighbourhoods:
        levels = range(len(parts[0].centres))
        return Neighbourhoods(
            [torch.cat([p.centres[lv] for p in parts]) for lv in levels],
            [torch.cat([p.groups[lv] for p in parts]) for lv in levels],
        )


@torch.no_grad()
def build_neighbourhoods(xyz: Tensor, config: NetConfig) -> Neighbourhoods:
    """FPS and ball query of every level. xyz: [B, N, 3] float32 -> Neighbourhoods (int32).

    FPS runs on all objects at once (its cost is the number of sequential steps); the ball query
    blocks its own work to stay in cache.
    """
    l_xyz = xyz.float()
    centres, groups = [], []
    for npoint, radius in zip(config.sa_npoints, config.sa_radii, strict=True):
        c_idx = farthest_point_sample(l_xyz, npoint)
        new_xyz = index_points(l_xyz, c_idx)
        groups.append(ball_query(radius, config.sa_nsample, l_xyz, new_xyz).int())
        centres.append(c_idx.int())
        l_xyz = new_xyz
    return Neighbourhoods(centres, groups)


def bn_last(bn: nn.Module, x: Tensor) -> Tensor:
    """BatchNorm over the last (channel) dim of a channels-last tensor [..., C]."""
    return bn(x.reshape(-1, x.shape[-1])).view(x.shape)


class SetAbstraction(nn.Module):
    """One set-abstraction level: group, shared MLP (Linear + BN + ReLU), max pool.

    Args: in_channels C (point features, xyz excluded), widths of the shared MLP.
    forward(xyz [B, N, 3], feats [B, N, C], centre_idx [B, S], group_idx [B, S, K])
        -> new_xyz [B, S, 3], new_feats [B, S, widths[-1]]
    The first layer acts on [p_j - c, f_j] (3 + C inputs). Being linear, it is evaluated once per
    point and the centre's share W_xyz c subtracted per group: exact, and K/(N/S) times cheaper.
    """

    def __init__(self, in_channels: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.first = nn.Linear(3 + in_channels, widths[0])
        self.rest = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:], strict=True))
        self.bns = nn.ModuleList(nn.BatchNorm1d(w) for w in widths)

    def forward(self, xyz: Tensor, feats: Tensor, centre_idx: Tensor, group_idx: Tensor) -> tuple[Tensor, Tensor]:
        new_xyz = index_points(xyz, centre_idx)
        per_point = self.first(torch.cat([xyz, feats], dim=-1))  # [B, N, C0]
        per_centre = new_xyz @ self.first.weight[:, :3].T  # [B, S, C0]
        h = index_points(per_point, group_idx) - per_centre[:, :, None]  # [B, S, K, C0]
        h = torch.relu(bn_last(self.bns[0], h))
        for lin, bn in zip(self.rest, self.bns[1:], strict=True):
            h = torch.relu(bn_last(bn, lin(h)))
        # max, not amax: its backward scatters into the winners' slots instead of masking the whole
        # [B, S, K, C] tensor; ties are repeats of one point, so the point's gradient is the same
        return new_xyz, h.max(dim=2).values


class PointNet2Encoder(nn.Module):
    """PointNet++ encoder: 4 SA levels (xyz as input feature), then Linear + BN + ReLU.

    forward(xyz [B, N, 3], nbhd: Neighbourhoods | None) -> [B, feat_dim]
    `nbhd` may be precomputed with build_neighbourhoods (training caches it per cloud).
    """

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        self.config = config
        levels, in_ch = [], 3
        for widths in config.sa_mlps:
            levels.append(SetAbstraction(in_ch, widths))
            in_ch = widths[-1]
        self.sa = nn.ModuleList(levels)
        self.head = nn.Linear(in_ch, config.feat_dim)
        self.head_bn = nn.BatchNorm1d(config.feat_dim)

    def forward(self, xyz: Tensor, nbhd: Neighbourhoods | None = None) -> Tensor:
        return self.top(self.pooled(xyz, nbhd))

    def pooled(self, xyz: Tensor, nbhd: Neighbourhoods | None = None) -> Tensor:
        """The set-abstraction levels alone: -> [B, C] per-object features before the head."""
        if nbhd is None:
            nbhd = build_neighbourhoods(xyz, self.config)
        nb = nbhd.long()
        l_xyz, l_feats = xyz, xyz
        for sa, c_idx, g_idx in zip(self.sa, nb.centres, nb.groups, strict=True):
            l_xyz, l_feats = sa(l_xyz, l_feats, c_idx, g_idx)
        return l_feats.amax(dim=1)  # the last level has one centre; pool in case a config has more

    def top(self, pooled: Tensor) -> Tensor:
        """The head: Linear + BN + ReLU over objects, [B, C] -> [B, feat_dim]."""
        return torch.relu(self.head_bn(self.head(pooled)))
