"""Sampling and grouping in torch and numpy ops: the formulation the C kernel (nets/_sampling.c)
replaced, kept as its test oracle and the bench's baseline (bench/bench_sampling.py). Never used
for serving or training.

Their results are the encoder's definition: trained models and the neighbourhood files on disk
(datasets.NeighbourhoodFiles) were built with them, so the kernel must equal them bit for bit. One
caveat, measured: torch's matmul sums in another order for a single centre than for blocks of
them, so for one centre this ball query can disagree with itself in the last bit; the kernel
follows the blocks, and the only level with one centre (the last) has a ball holding every point.
"""

from __future__ import annotations

import warnings

import numpy as np
import torch
from torch import Tensor

from services.nets.pointnet2 import index_points, priority_order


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


# Scripted, as it ran when it served (the bench's baseline is the code the kernel replaced): without
# Python, and so without the GIL, between its ~10 small ops per step. TorchScript is deprecated in
# favour of torch.compile, which needs a C++ toolchain at run time; the warning is silenced, once.
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    _fps_steps_scripted = torch.jit.script(_fps_steps)


def farthest_point_sample(xyz: Tensor, npoint: int) -> Tensor:
    """Farthest point sampling in torch ops (pointnet2.farthest_point_sample's definition).

    xyz: [B, N, 3] -> idx: [B, npoint] (long), indices into N.
    Starts at the point farthest from the centroid (not at index 0) so that the sample, and with
    it the encoder, does not depend on the order of the points. The loop is _fps_steps.
    """
    xyz = xyz.detach().float()
    far = (xyz - xyz.mean(1, keepdim=True)).square().sum(-1).argmax(-1)
    return _fps_steps_scripted(xyz.permute(2, 0, 1).contiguous(), far, npoint).T.contiguous()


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
    """PointNet++ ball query in torch and numpy ops (pointnet2.ball_query's definition).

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
