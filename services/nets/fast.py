"""Fast inference path of the PointNet++ encoder: the function of PointNet2Encoder in eval mode.

What makes it fast (exact unless noted): BatchNorm folded into the linear layers; bias + ReLU fused
into oneDNN matmuls, the last layer's too, so that max pooling sees non-negative values and runs
as an integer max on their bits (_max_pool); blocks of about 16k group members sized to stay in
cache; objects sharded over single-threaded workers (ObjectShards); bfloat16 matmuls on AMX (not
exact: see bench/bench_model.py (d)). Relative coordinates p - c are formed in float32 before the
rounding, which would otherwise eat the digits of a small difference of two nearby points. Never
trains."""

from __future__ import annotations

import ctypes
import functools
import threading
import weakref
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from services.nets.pointnet2 import Neighbourhoods, PointNet2Encoder, SetAbstraction, index_points


def fold_bn(lin: nn.Module, bn: nn.Module) -> tuple[Tensor, Tensor]:
    """Eval-mode Linear followed by BN as one affine map: -> (weight [O, I], bias [O]) float32."""
    assert isinstance(lin, nn.Linear) and isinstance(bn, nn.BatchNorm1d)
    assert bn.running_var is not None and bn.running_mean is not None
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    bias = lin.bias if lin.bias is not None else torch.zeros_like(scale)
    return (lin.weight * scale[:, None]).detach().clone(), ((bias - bn.running_mean) * scale + bn.bias).detach()


@dataclass
class _Level:
    """Folded weights of one SA level: every layer as (weight [O, I], bias [O]) in the compute dtype."""

    dtype: torch.dtype  # compute dtype of this level's matmuls
    layers: list[tuple[Tensor, Tensor]]  # the first acts on [p - c, f]


_NARROW = 32
"""Widest level input (3 + C) gathered in float32 and rounded after: for level 1 ([p - c, p], 6 wide)
that is half the cost of gathering in bfloat16 and patching p - c in (measured); wider levels would
gather twice the bytes."""


def _max_pool(h: Tensor, k: int) -> Tensor:
    """Max over groups of k consecutive rows of a non-negative h [R * k, C] -> [R, C] float32.

    Non-negative floats order as their bit patterns read as integers, and torch's integer amax is
    vectorised where its bfloat16 one is not: 5x faster, and exact (measured: the bfloat16 amax
    was 29% of the encoder). -0.0 reads as the smallest integer, so it never beats a real value.
    """
    bits = {torch.bfloat16: torch.int16, torch.float32: torch.int32}[h.dtype]
    return h.view(bits).view(-1, k, h.shape[-1]).amax(dim=1).view(h.dtype).float()


def _linear_relu(x: Tensor, w: Tensor, b: Tensor) -> Tensor:
    """relu(x w^T + b) in one oneDNN call (bias and ReLU fused into the matmul) when available."""
    if x.dtype == torch.bfloat16 and _fused_works():
        return torch.ops.mkldnn._linear_pointwise(x, w, b, "relu", [], "")
    return F.linear(x, w, b).relu_()


@functools.cache
def _fused_works() -> bool:
    """Whether oneDNN's fused bfloat16 linear runs here: it exists in every build but has no kernel
    on CPUs without AVX512 ("could not create a primitive descriptor", seen on an AVX2-only EPYC)."""
    if not hasattr(torch.ops.mkldnn, "_linear_pointwise"):
        return False
    x = torch.ones(2, 4, dtype=torch.bfloat16)
    try:
        torch.ops.mkldnn._linear_pointwise(
            x, torch.ones(3, 4, dtype=torch.bfloat16), torch.zeros(3, dtype=torch.bfloat16), "relu", [], ""
        )
    except RuntimeError:
        return False
    return True


def tune_allocator() -> bool:
    """Ask glibc malloc to keep freed memory for reuse instead of returning it to the OS.

    Each encode allocates and frees tens of MB-sized activations; by default glibc maps them
    fresh every time, and the page faults cost ~0.06 s of a 70-object encode (38k faults per
    call, measured; 4k after this). M_MMAP_THRESHOLD to its 32 MB maximum and M_TRIM_THRESHOLD to
    1 GB: the process keeps up to its peak working set. Process-wide, best effort: False where
    there is no glibc.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        return bool(libc.mallopt(m_mmap_threshold, 32 << 20) and libc.mallopt(m_trim_threshold, 1 << 30))
    except (OSError, AttributeError):
        return False


def precision_dtypes(precision: str, levels: int) -> tuple[torch.dtype, ...]:
    """Compute dtype per SA level: "bfloat16", "float32", or "mixed" (float32 for the first half of
    the levels, where rounding errors are born and then amplified, bfloat16 after)."""
    bf16, f32 = torch.bfloat16, torch.float32
    half = levels // 2
    table = {
        "bfloat16": (bf16,) * levels,
        "float32": (f32,) * levels,
        "mixed": (f32,) * half + (bf16,) * (levels - half),
    }
    if precision not in table:
        raise ValueError(f"precision must be one of {sorted(table)}, got {precision!r}")
    return table[precision]


def bf16_supported() -> bool:
    """True when this CPU has native bfloat16 matmuls (AMX or AVX512-BF16); else bf16 is emulated, slow."""
    try:
        with open("/proc/cpuinfo") as fh:
            flags = fh.read()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


class FastEncoder:
    """Inference-only twin of a PointNet2Encoder (snapshot of its weights at construction).

    __call__(xyz [B, N, 3] float32, nbhd: Neighbourhoods) -> [B, feat_dim] float32.
    dtype: compute dtype of the matmuls (torch.bfloat16 or torch.float32), or one per level.
    rows: group members (centres x neighbours) per matmul, sized so activations stay in cache.
    """

    def __init__(
        self,
        encoder: PointNet2Encoder,
        dtype: torch.dtype | tuple[torch.dtype, ...] = torch.bfloat16,
        rows: int = 16384,
    ):
        dtypes = dtype if isinstance(dtype, tuple) else (dtype,) * len(encoder.sa)
        self.rows = rows
        self.levels: list[_Level] = []
        for sa, dtype in zip(encoder.sa, dtypes, strict=True):
            assert isinstance(sa, SetAbstraction)
            folded = [fold_bn(lin, bn) for lin, bn in zip([sa.first, *sa.rest], sa.bns, strict=True)]
            self.levels.append(_Level(dtype, [(w.to(dtype).contiguous(), b.to(dtype)) for w, b in folded]))
        self.head_w, self.head_b = fold_bn(encoder.head, encoder.head_bn)

    def _level(self, lv: _Level, xyz: Tensor, feats: Tensor, c_idx: Tensor, g_idx: Tensor):
        """One SA level on a chunk: xyz [B, N, 3] f32, feats [B, N, C] -> ([B, S, 3], [B, S, C_out] f32).

        Centres in blocks of about `rows` group members (an object's level 1 alone has 32768).
        """
        new_xyz = index_points(xyz, c_idx)
        source = torch.cat([xyz, feats.to(xyz.dtype)], dim=-1)  # [B, N, 3 + C], gathered per block
        if source.shape[-1] > _NARROW:
            source = source.to(lv.dtype)
        step = max(1, self.rows // (g_idx.shape[0] * g_idx.shape[2]))
        pooled = [
            self._block(lv, xyz, source, new_xyz[:, j : j + step], g_idx[:, j : j + step])
            for j in range(0, g_idx.shape[1], step)
        ]
        return new_xyz, torch.cat(pooled, dim=1)

    @staticmethod
    def _block(lv: _Level, xyz: Tensor, source: Tensor, centres: Tensor, g_idx: Tensor) -> Tensor:
        """Shared MLP and max pool of a block of groups: -> [B, s, C_out] float32."""
        h = index_points(source, g_idx)  # [B, s, K, 3 + C]
        if h.dtype != lv.dtype:  # a narrow float32 source (level 1): p - c in place, then round once
            h[..., :3] -= centres[:, :, None]
            h = h.to(lv.dtype)
        else:  # wide: rows gathered in the compute dtype, the xyz columns overwritten with p - c in float32
            h[..., :3] = index_points(xyz, g_idx) - centres[:, :, None]
        b, s, k, _ = h.shape
        h = h.view(b * s * k, -1)
        *hidden, (w, bias) = lv.layers
        for hw, hb in hidden:
            h = _linear_relu(h, hw, hb)
        if lv.dtype == torch.bfloat16:  # fused bias + ReLU, then the integer max
            return _max_pool(_linear_relu(h, w, bias), k).view(b, s, -1)
        # float32 has no fused ReLU: bias and ReLU after the max (both commute with it), on K times fewer values
        return F.linear(h, w).view(b, s, k, -1).amax(dim=2).add_(bias).relu_()

    @torch.inference_mode()
    def __call__(self, xyz: Tensor, nbhd: Neighbourhoods) -> Tensor:
        # Level by level over all objects, each in chunks of about `rows` group members: the
        # activations of a chunk then stay in cache, which matters more than any matmul trick
        # here (a [262144, 128] bf16 output runs at a fifth of the speed of a [32768, 128] one).
        nb = nbhd.long()
        l_xyz, l_feats = xyz.float(), xyz.float()
        for lv, c_idx, g_idx in zip(self.levels, nb.centres, nb.groups, strict=True):
            per_object = g_idx.shape[1] * g_idx.shape[2]
            step = max(1, self.rows // per_object)
            parts = [
                self._level(lv, l_xyz[s : s + step], l_feats[s : s + step], c_idx[s : s + step], g_idx[s : s + step])
                for s in range(0, xyz.shape[0], step)
            ]
            l_xyz = torch.cat([p[0] for p in parts])
            l_feats = torch.cat([p[1] for p in parts])
        pooled = l_feats.amax(dim=1)
        return F.linear(pooled, self.head_w, self.head_b).relu_()


class ObjectShards:
    """Run a per-object function over shards of objects on `n` threads with ONE intra-op thread each.

    Why: with torch's own 2 intra-op threads every small op of FPS and every layer ends at a
    barrier, and on a shared machine a descheduled thread stalls the other at each one (measured
    4x slower under load). Independent objects need no barriers: each worker takes a shard.
    torch.set_num_threads is per thread but also sets the default of threads created later, so the
    caller's setting is restored once the workers are pinned to one thread.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.pool = ThreadPoolExecutor(n, thread_name_prefix="encode-shard")
        before = torch.get_num_threads()
        ready = threading.Barrier(n)

        def pin() -> None:
            torch.set_num_threads(1)
            torch.ones(1 << 17).add_(1)  # first parallel op: the thread adopts 1 thread for good
            ready.wait()  # one pin per worker thread

        for fut in [self.pool.submit(pin) for _ in range(n)]:
            fut.result()
        torch.set_num_threads(before)
        weakref.finalize(self, self.pool.shutdown, False)  # a dropped model version frees its threads

    def map(self, fn: Callable[[Tensor], Tensor], xyz: Tensor) -> Tensor:
        """fn: [n_i, ...] -> [n_i, F] per shard; -> [N, F], shards concatenated in order."""
        shards = [s for s in torch.tensor_split(xyz, self.n) if s.shape[0]]

        def run(part: Tensor) -> Tensor:
            with torch.inference_mode():
                return fn(part)

        return torch.cat([f.result() for f in [self.pool.submit(run, part) for part in shards]])

    def close(self) -> None:
        self.pool.shutdown(wait=False)
