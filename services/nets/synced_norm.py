"""BatchNorm whose statistics span several threads' batches: one batch, computed in shares.

BR training runs a step's clouds in shares on single-threaded workers (services/model/training.py).
A share normalised with its own statistics (ghost BatchNorm) cost held-out accuracy (R^b AP 0.573
-> 0.332, bench/bench_shares_accuracy.py). Here each layer's mean and variance, and in the backward
pass the two sums its gradient needs, are gathered across the workers at a barrier, so the shares
compute the batch's BatchNorm exactly (up to float rounding), running statistics included.

Every worker combines the gathered parts itself, in rank order: the same operations on the same
inputs, so all get identical results and the step stays deterministic. CUDA's SyncBatchNorm
primitives (torch.batch_norm_stats and its kin) have no CPU kernels, hence this.
"""

from __future__ import annotations

import threading
from typing import Any

import torch
from torch import Tensor, nn

__all__ = ["NormGroup", "SyncedNorm", "ordered_sum"]


class NormGroup:
    """The workers of one step: gather(rank, item) returns every rank's item, in rank order, once
    all have called it. A worker that fails must call abort(), or the others wait at the barrier
    until the timeout."""

    def __init__(self, n: int, timeout: float = 600.0) -> None:
        self.n = n
        self._slots: list[Any] = [None] * n
        self._gathered: list[Any] = []
        self._barrier = threading.Barrier(n, action=self._snapshot, timeout=timeout)

    def _snapshot(self) -> None:  # runs once, in the last thread to arrive, before any is released
        self._gathered = list(self._slots)

    def gather(self, rank: int, item: Any) -> list[Any]:
        self._slots[rank] = item
        self._barrier.wait()
        # a fast worker may reach the next gather and write its slot before we return, but the next
        # snapshot needs us there too, so the list we read is still this gather's
        return self._gathered

    def abort(self) -> None:
        self._barrier.abort()

    def reset(self) -> None:
        self._barrier.reset()


class SyncedNorm(nn.Module):
    """Rank `rank`'s view of BatchNorm1d `bn` (training mode only): normalises x [M, C] with the
    statistics of all ranks' rows and updates bn's running statistics once per step (rank 0).
    bn's weight and bias are used as they are; the gradients each rank returns for them cover its
    own rows, so the caller sums them over the ranks."""

    def __init__(self, bn: nn.BatchNorm1d, group: NormGroup, rank: int) -> None:
        super().__init__()
        if bn.momentum is None or not bn.affine:
            raise ValueError("SyncedNorm needs an affine BatchNorm with a momentum")
        self.bn, self.group, self.rank = bn, group, rank

    def forward(self, x: Tensor) -> Tensor:
        if not self.training:
            raise RuntimeError("SyncedNorm is for training steps; evaluate with the BatchNorm itself")
        with torch.no_grad():
            # the fused kernel of BatchNorm's own statistics (var_mean over dim 0 is 15x slower here)
            mean, var = torch.batch_norm_update_stats(x.float(), None, None, 0.0)
            parts = self.group.gather(self.rank, (x.shape[0], mean, var))
            total = sum(n for n, _, _ in parts)
            g_mean = ordered_sum([n * m for n, m, _ in parts]) / total
            g_var = ordered_sum([n * (v + (m - g_mean) ** 2) for n, m, v in parts]) / total
            if self.rank == 0:
                self._update_running(g_mean, g_var, total)
        out: Tensor = _Normalise.apply(x, self.bn.weight, self.bn.bias, g_mean, g_var, self.bn.eps, total, self)
        return out

    def _update_running(self, mean: Tensor, var: Tensor, total: int) -> None:
        bn, m = self.bn, float(self.bn.momentum or 0.0)
        assert bn.running_mean is not None and bn.running_var is not None
        bn.running_mean.mul_(1 - m).add_(mean, alpha=m)
        bn.running_var.mul_(1 - m).add_(var * (total / max(total - 1, 1)), alpha=m)  # unbiased, as torch
        if bn.num_batches_tracked is not None:
            bn.num_batches_tracked.add_(1)


def ordered_sum(parts: list[Tensor]) -> Tensor:
    """parts[0] + parts[1] + ..., in that order: the same result on every rank, run after run."""
    total = parts[0]
    for p in parts[1:]:
        total = total + p
    return total


class _Normalise(torch.autograd.Function):
    """y = (x - mean) / sqrt(var + eps) * w + b with the group's mean and var; the backward pass
    gathers sum(g) and sum(g * xhat) over the group (the batch's BatchNorm gradient)."""

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: Any, x: Tensor, w: Tensor, b: Tensor, mean: Tensor, var: Tensor, eps: float, total: int, norm: SyncedNorm
    ) -> Tensor:
        invstd = torch.rsqrt(var + eps)
        scale = w.detach() * invstd
        ctx.save_for_backward(x, w, mean, invstd)
        ctx.total, ctx.norm = total, norm
        return torch.addcmul(b.detach() - mean * scale, x.float(), scale).to(x.dtype)

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor | None, ...]:  # type: ignore[override]
        x, w, mean, invstd = ctx.saved_tensors
        g, x32 = grad.float(), x.float()
        # BatchNorm's fused backward, asked for the weight and bias gradients only: sum(g * xhat) and
        # sum(g) over this rank's rows, with the group's mean and invstd
        _, sum_gxhat, sum_g = torch.ops.aten.native_batch_norm_backward(
            g, x32, w, None, None, mean, invstd, True, 0.0, [False, True, True]
        )
        parts = ctx.norm.group.gather(ctx.norm.rank, (sum_g, sum_gxhat))
        all_g = ordered_sum([p[0] for p in parts])
        all_gxhat = ordered_sum([p[1] for p in parts])
        # dx = k g - (k / n)(sum g + xhat sum(g xhat)), k = w invstd, xhat = (x - mean) invstd:
        # as k g + a x + c, two fused passes over the rows
        k = w * invstd
        a = -(k * invstd / ctx.total) * all_gxhat
        c = -(k / ctx.total) * all_g - a * mean
        dx = torch.addcmul(torch.addcmul(c, x32, a), g, k).to(x.dtype)
        return dx, sum_gxhat, sum_g, None, None, None, None, None
