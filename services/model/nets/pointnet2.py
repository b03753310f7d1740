"""PointNet++ (single-scale grouping) object encoder in pure PyTorch; CPU first, no compiled kernels.

Sampling and grouping depend only on the cloud, never on weights: they are free functions whose
result (`Neighbourhoods`) is computed once per cloud and reused by every training epoch and by the
fast inference path (nets/fast.py). Layers work channels-last ([..., C]) with nn.Linear.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from services.model.nets.config import NetConfig


def _fps_steps(planes: Tensor, far: Tensor, npoint: int) -> Tensor:
    """The sequential loop of farthest_point_sample: planes [3, B, N], far [B] -> idx [npoint, B].

    Three [B, N] coordinate planes and preallocated buffers updated in place: a few vector ops
    per step, npoint steps.
    """
    b, n = planes.shape[1], planes.shape[2]
    flat = planes.permute(1, 2, 0).reshape(-1, 3)
    offset = torch.arange(b) * n
    idx = torch.empty(npoint, b, dtype=torch.long)
    nearest = torch.full((b, n), float("inf"))
    d, tmp = torch.empty(b, n), torch.empty(b, n)
    for k in range(npoint):
        idx[k] = far
        p = flat.index_select(0, far + offset)  # [B, 3]
        torch.sub(planes[0], p[:, 0:1], out=d).square_()
        torch.sub(planes[1], p[:, 1:2], out=tmp)
        d.addcmul_(tmp, tmp)
        torch.sub(planes[2], p[:, 2:3], out=tmp)
        d.addcmul_(tmp, tmp)
        torch.minimum(nearest, d, out=nearest)
        far = torch.max(nearest, 1)[1]  # the first maximum; max is 3x faster than argmax here
    return idx


# Scripted, the loop runs without Python and so without the GIL: two threads sampling two shards
# of objects at once (ObjectShards) no longer wait on each other at every one of their ~5000 small
# ops (measured: 0.09 s for both shards as Python, 0.055 s scripted, 0.035 s for one alone; the
# cold 70-object encode gains 0.02-0.04 s). TorchScript is deprecated in favour of torch.compile,
# which needs a C++ toolchain at run time; the warning is silenced here, once.
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    _fps_steps_scripted = torch.jit.script(_fps_steps)


def farthest_point_sample(xyz: Tensor, npoint: int) -> Tensor:
    """Farthest point sampling.

    xyz: [B, N, 3] -> idx: [B, npoint] (long), indices into N.
    Starts at the point farthest from the centroid (not at index 0) so that the sample, and with
    it the encoder, does not depend on the order of the points. The loop is _fps_steps.
    """
    xyz = xyz.detach().float()
    far = (xyz - xyz.mean(1, keepdim=True)).square().sum(-1).argmax(-1)
    return _fps_steps_scripted(xyz.permute(2, 0, 1).contiguous(), far, npoint).T.contiguous()


def square_distance(a: Tensor, b: Tensor) -> Tensor:
    """a: [B, S, 3], b: [B, N, 3] -> [B, S, N] squared distances (one batched matmul; cdist is slower)."""
    d = torch.baddbmm(b.square().sum(-1)[:, None, :], a, b.transpose(1, 2), alpha=-2.0)
    return d.add_(a.square().sum(-1)[:, :, None])


def priority_order(xyz: Tensor) -> Tensor:
    """xyz: [B, N, 3] -> [B, N] a pseudo-random permutation that depends only on the coordinates.

    A 64-bit hash of each point's float bits: the same cloud in any point order gets the same
    ranking of its points, so "the first K in this order" is an order-free random subset.
    """
    bits = xyz.contiguous().view(torch.int32).long()
    key = (bits[..., 0] * 73856093) ^ (bits[..., 1] * 19349663) ^ (bits[..., 2] * 83492791)
    key = (key ^ (key >> 29)) * -7046029254386353131  # 64-bit mix (wraps), spreads nearby keys
    return (key ^ (key >> 32)).argsort(dim=1)


_BLOCK = 1 << 18
"""Ball-query mask elements per block: 1 MB of float32 dot products, which stays in L2."""


def first_in_ball(inside: np.ndarray, k: int) -> np.ndarray:
    """inside: [R, N] bool -> [R, k] int64, the column positions of each row's first k trues.

    Slots beyond a row's count repeat its first position; a row with no true gets 0.
    """
    return _first_in_ball(inside, k)[0]


def _first_in_ball(inside: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """first_in_ball, and each row's number of trues.

    The numpy/torch split is by speed: torch's int16 row cumsum is ~4x numpy's, numpy's compares
    and flatnonzero are ~10x torch's on bool arrays.
    """
    r, n = inside.shape
    count = torch.from_numpy(inside).cumsum(-1, dtype=torch.int16 if n < 32767 else torch.int32).numpy()
    keep = count <= k
    keep &= inside
    flat = np.flatnonzero(keep)  # row-major, so each row's first min(k, count) positions in order
    if flat.size == r * k:  # every row has k or more (rows hold at most k): the common case
        return flat.reshape(r, k) % n, count[:, -1]
    sizes = np.minimum(count[:, -1], k).astype(np.int64)
    start = np.cumsum(sizes) - sizes
    slot = np.arange(k)
    pos = np.where(slot < sizes[:, None], start[:, None] + slot, start[:, None])
    out = flat[np.minimum(pos, flat.size - 1)] % n if flat.size else np.zeros((r, k), dtype=np.int64)
    out[sizes == 0] = 0
    return out, count[:, -1]


def ball_query(radius: float, nsample: int, xyz: Tensor, new_xyz: Tensor, prefix: bool = True) -> Tensor:
    """PointNet++ ball query: the first `nsample` points within `radius` of each centre.

    xyz: [B, N, 3], new_xyz: [B, S, 3] -> idx: [B, S, nsample] (long) into N.
    "First" is in priority_order, not in index order (the original op), so the grouping does not
    depend on the order of the points; with shuffled clouds both are a random subset of the ball.
    Slots beyond the points inside the ball repeat the first one (max pooling ignores repeats); an
    empty ball (a centre that is not a point of xyz) gets the top-priority point.
    Inside the ball as c.p - |p|^2 / 2 >= (|c|^2 - r^2) / 2: one matmul and one compare per block
    of centres, blocks of objects or centres sized to stay in cache, then first_in_ball.
    Where that is a quarter of the cloud or less, only the first 32 x nsample points in priority
    order are searched at first: the answer is theirs whenever they hold nsample of the ball (on
    benchmark clouds at the `cpu` preset's first level, all but 0.2% of balls, which hold 418 of
    2,048 points on average); the other balls are searched whole. The result is the same as
    searching every ball whole; the `cpu` preset's ball queries take half the time (the `paper`
    preset's 32 neighbours of 0.1 m balls gain nothing: it searches whole clouds). prefix=False
    searches every ball whole (bench/bench_sampling.py's baseline).
    """
    b, n, _ = xyz.shape
    s = new_xyz.shape[1]
    xyz, new_xyz = xyz.detach().float(), new_xyz.detach().float()
    order = priority_order(xyz)
    pts = index_points(xyz, order)  # columns in priority order
    p_side = torch.cat([pts, -0.5 * pts.square().sum(-1, keepdim=True)], -1).mT.contiguous()  # [B, 4, N]
    c_side = torch.cat([new_xyz, torch.ones_like(new_xyz[..., :1])], -1)  # [B, S, 4]
    thresh = (0.5 * (new_xyz.square().sum(-1) - radius * radius))[..., None].numpy()  # [B, S, 1]
    m = 32 * nsample if prefix and 128 * nsample <= n else n  # a prefix only where it is a quarter of the cloud or less
    head = p_side[..., :m].contiguous()
    objects, rows = max(1, _BLOCK // (s * m)), max(1, _BLOCK // m)
    pos = np.empty((b, s, nsample), dtype=np.int64)
    found = np.empty((b, s), dtype=np.int64)
    for i in range(0, b, objects):
        for j in range(0, s, rows):
            dots = torch.bmm(c_side[i : i + objects, j : j + rows], head[i : i + objects]).numpy()
            inside = dots >= thresh[i : i + objects, j : j + rows]
            part, count = _first_in_ball(inside.reshape(-1, m), nsample)
            pos[i : i + objects, j : j + rows] = part.reshape(*inside.shape[:2], nsample)
            found[i : i + objects, j : j + rows] = count.reshape(inside.shape[:2])
    if m < n:
        for obj in np.flatnonzero((found < nsample).any(1)):
            short = np.flatnonzero(found[obj] < nsample)
            dots = (c_side[obj, short] @ p_side[obj]).numpy()
            pos[obj, short] = first_in_ball(dots >= thresh[obj, short], nsample)
    return order.gather(1, torch.from_numpy(pos).view(b, -1)).view(b, s, nsample)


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
