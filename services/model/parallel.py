"""Data-parallel BR training on Ray Train (``TorchTrainer``, gloo over TCP): a job with
``train_workers`` > 1 on a cluster (``IFR_RAY_ADDRESS``).

A step is the same step as in one process on the whole batch, up to float rounding: the step's
distinct clouds are split over the workers in order; each worker runs its share through the
set-abstraction levels, whose BatchNorm layers normalise with the statistics of the whole step
(``AllReduceNorm``: the sums are all-reduced, and the all-reduce is differentiable, so the backward
pass sees the whole-batch statistics too); the pooled features are all-gathered (differentiable: each
worker's share gets the gradient of every worker's loss); every worker then runs the encoder's head
and the pair head on all the step's objects, with the loss divided by the number of workers, and the
gradients are all-reduced (summed), which is what DDP does. Hence: set-abstraction gradients are the
sum of the shares' (each share's own), the heads' are the world's copies of 1/world of the whole,
both equal to the single-process gradient. Why not torch's SyncBatchNorm: it has no CPU path.

The driver (the job's worker process) ships the bundle and the training data through Ray's object
store, receives each epoch's report from rank 0 through a small actor (so the job shows progress),
and asks the workers to stop through the same actor; rank 0 broadcasts the stop flag, so every
worker stops at the same step (a collective left waiting would hang the others).
"""

from __future__ import annotations

import io
import threading
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor, nn

from services.model.bundle import ModelBundle
from services.model.datasets import CloudPool, SceneRows, TrainingData, scene_steps
from services.model.training import EpochReport, _br_heldout, _pairs, resolve_precision, weighted_bce
from services.nets.pointnet2 import PointNet2Encoder, SetAbstraction


class _AllReduce(torch.autograd.Function):
    """Sum over workers; the gradient of a sum every worker uses is the sum of their gradients."""

    @staticmethod
    def forward(ctx: Any, x: Tensor) -> Tensor:
        out = x.detach().clone()
        dist.all_reduce(out)
        return out

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> Tensor:
        out = grad.contiguous().clone()
        dist.all_reduce(out)
        return out


class _AllGather(torch.autograd.Function):
    """Every worker's x stacked [world, ...]; x's gradient is the sum of every worker's gradient of its
    copy of x (a reduce-scatter, done as an all-reduce: the tensors are small)."""

    @staticmethod
    def forward(ctx: Any, x: Tensor) -> Tensor:
        ctx.rank = dist.get_rank()
        parts = [torch.empty_like(x) for _ in range(dist.get_world_size())]
        dist.all_gather(parts, x.detach().contiguous())
        return torch.stack(parts)

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> Tensor:
        out = grad.contiguous().clone()
        dist.all_reduce(out)
        return out[ctx.rank]


class AllReduceNorm(nn.BatchNorm1d):
    """A BatchNorm1d whose training-mode statistics are those of every worker's batch together
    (two differentiable all-reduces: the sum, then the sum of squared deviations from the mean).
    Created by ``sharing(bn)``: the same parameters and running buffers as ``bn``, so an optimiser of
    the original module steps it and eval mode is plain BatchNorm. With ``local`` set it is ``bn``."""

    local: bool = False

    @classmethod
    def sharing(cls, bn: nn.BatchNorm1d) -> AllReduceNorm:
        out = cls(bn.num_features, eps=bn.eps, momentum=bn.momentum)
        out._parameters = bn._parameters  # the very tensors: one set of weights
        out._buffers = bn._buffers
        return out.train(bn.training)

    def forward(self, x: Tensor) -> Tensor:
        if not self.training or self.local:
            return super().forward(x)
        assert self.weight is not None and self.bias is not None
        assert self.running_mean is not None and self.running_var is not None
        count = torch.tensor([float(x.shape[0])], dtype=x.dtype)
        total = _AllReduce.apply(torch.cat([x.sum(dim=0), count]))
        n = total[-1]
        mean = total[:-1] / n
        centred = x - mean
        var = _AllReduce.apply(centred.square().sum(dim=0)) / n
        with torch.no_grad():
            m = 0.1 if self.momentum is None else self.momentum
            self.running_mean.mul_(1 - m).add_(mean.detach(), alpha=m)
            self.running_var.mul_(1 - m).add_(var.detach() * n / (n - 1).clamp(min=1), alpha=m)
            if self.num_batches_tracked is not None:
                self.num_batches_tracked.add_(1)
        return centred * torch.rsqrt(var + self.eps) * self.weight + self.bias


def _norms(encoder: PointNet2Encoder) -> list[AllReduceNorm]:
    """Swap every set-abstraction BatchNorm of ``encoder`` for an AllReduceNorm sharing it."""
    out = []
    for level in encoder.sa:
        assert isinstance(level, SetAbstraction)
        wrapped = [AllReduceNorm.sharing(bn) for bn in level.bns]  # type: ignore[arg-type]
        level.bns = nn.ModuleList(wrapped)
        out += wrapped
    return out


def _restore(encoder: PointNet2Encoder) -> None:
    for level in encoder.sa:
        assert isinstance(level, SetAbstraction)
        plain = []
        for bn in level.bns:
            assert isinstance(bn, AllReduceNorm)
            twin = nn.BatchNorm1d(bn.num_features, eps=bn.eps, momentum=bn.momentum)
            twin._parameters, twin._buffers = bn._parameters, bn._buffers
            plain.append(twin.train(bn.training))
        level.bns = nn.ModuleList(plain)


def parallel_step(
    bundle: ModelBundle,
    pool: CloudPool,
    scenes: list[SceneRows],
    precision: str,
    pairs: Tensor,
    rank: int,
    world: int,
    norms: list[AllReduceNorm],
) -> float:
    """One optimiser step's loss and gradients on this worker, all-reduced: after it every worker
    holds the gradient of the whole step. -> the step's loss."""
    offsets = np.cumsum([0] + [s.n for s in scenes[:-1]]).tolist()
    objects = torch.cat([s.clouds for s in scenes])
    trig, resp, same, target = (x[pairs] for x in _pairs(scenes, offsets))
    used = torch.unique(torch.cat([trig, resp]))
    clouds, inverse = torch.unique(objects[used], return_inverse=True)
    slot = torch.full((objects.shape[0],), -1, dtype=torch.long)
    slot[used] = inverse
    encoder = bundle.br.encoder
    split = clouds.shape[0] >= world  # every worker needs a cloud; a smaller step runs whole on each
    for norm in norms:
        norm.local = not split
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16"):
        if split:
            shares = torch.tensor_split(clouds, world)
            mine = shares[rank]
            pooled = encoder.pooled(pool.xyz[mine], pool.nbhd.select(mine)).float()
            width = max(s.shape[0] for s in shares)  # all_gather wants equal shapes: pad, then cut
            padded = torch.cat([pooled, pooled.new_zeros(width - pooled.shape[0], pooled.shape[1])])
            gathered = _AllGather.apply(padded)
            pooled = torch.cat([g[: s.shape[0]] for g, s in zip(gathered, shares, strict=True)])
        else:
            pooled = encoder.pooled(pool.xyz[clouds], pool.nbhd.select(clouds)).float()
    feats = encoder.top(pooled)
    loss = weighted_bce(bundle.br.head(feats[slot[trig]], feats[slot[resp]], same), target, bundle.config.pos_weight)
    (loss / world if split else loss).backward()
    if split:
        for p in bundle.br.parameters():
            if p.grad is not None:
                dist.all_reduce(p.grad)
    return loss.item()


def _to_bytes(bundle: ModelBundle) -> bytes:
    buffer = io.BytesIO()
    torch.save({"br": bundle.br.state_dict(), "sr": bundle.sr.state_dict()}, buffer)
    return buffer.getvalue()


def _load_state(bundle: ModelBundle, blob: bytes) -> None:
    state = torch.load(io.BytesIO(blob), weights_only=True)
    bundle.br.load_state_dict(state["br"])
    bundle.sr.load_state_dict(state["sr"])


def _worker_loop(config: dict[str, Any]) -> None:
    """Ray Train's per-worker function: BR epochs (or, for the tests, one step's gradients)."""
    import ray
    import ray.train

    context = ray.train.get_context()
    rank, world = context.get_world_rank(), context.get_world_size()
    torch.set_num_threads(config["threads"])
    bundle, data = ray.get(config["payload"])
    control = config["control"]
    norms = _norms(bundle.br.encoder)
    rng = np.random.default_rng(config["seed"])
    torch.manual_seed(config["seed"])
    opt = torch.optim.Adam(bundle.br.parameters(), lr=config["lr"], weight_decay=config["weight_decay"])
    if config.get("gradients_of_first_step"):
        bundle.br.train()
        scenes = next(iter(scene_steps(data.scenes, config["scenes_per_step"], rng)))
        total = sum(s.rows.numel() * s.n for s in scenes)
        parallel_step(bundle, data.pool, scenes, config["precision"], torch.arange(total), rank, world, norms)
        if rank == 0:
            grads = {n: p.grad.clone() for n, p in bundle.br.named_parameters() if p.grad is not None}
            ray.get(control.finish.remote(grads))
        return
    stop = torch.zeros(1)
    for epoch in range(1, config["epochs"] + 1):
        bundle.br.train()
        losses: list[float] = []
        for scenes in scene_steps(data.scenes, config["scenes_per_step"], rng):
            if rank == 0:
                stop[0] = float(ray.get(control.stop_requested.remote()))
            dist.broadcast(stop, src=0)
            if stop.item():
                break
            total = sum(s.rows.numel() * s.n for s in scenes)
            order = torch.from_numpy(rng.permutation(total))
            batch = config["batch_size"] or total
            for chunk in torch.tensor_split(order, max(1, -(-total // batch))):
                if chunk.numel() >= 2:
                    opt.zero_grad(set_to_none=True)
                    losses.append(
                        parallel_step(bundle, data.pool, scenes, config["precision"], chunk, rank, world, norms)
                    )
                    opt.step()
        bundle.br.eval()
        if stop.item():
            break
        if rank == 0:
            _restore(bundle.br.encoder)  # the held-out pass folds plain BatchNorm layers
            held = _br_heldout(bundle, data.pool, data.held_scenes)
            norms = _norms(bundle.br.encoder)
            report = EpochReport(
                "br", epoch, config["epochs"], float(np.mean(losses)) if losses else float("nan"), *held
            )
            ray.get(control.report.remote(asdict(report)))
    if rank == 0:
        _restore(bundle.br.encoder)
        ray.get(control.finish.remote(_to_bytes(bundle)))


def _control_actor() -> Any:
    import ray

    @ray.remote(num_cpus=0)
    class Control:
        """Between the job's driver and the workers: epoch reports in, a stop flag out, the result."""

        def __init__(self) -> None:
            self.reports: list[dict[str, Any]] = []
            self.stop = False
            self.result: Any = None

        def report(self, report: dict[str, Any]) -> None:
            self.reports.append(report)

        def take_reports(self) -> list[dict[str, Any]]:
            out, self.reports = self.reports, []
            return out

        def request_stop(self) -> None:
            self.stop = True

        def stop_requested(self) -> bool:
            return self.stop

        def finish(self, result: Any) -> None:
            self.result = result

        def get_result(self) -> Any:
            return self.result

    return Control.remote()  # type: ignore[attr-defined]


def _fit_on_ray(
    bundle: ModelBundle,
    data: TrainingData,
    workers: int,
    config: dict[str, Any],
    on_report: Callable[[dict[str, Any]], None],
    should_stop: Callable[[], bool] | None,
) -> Any:
    from ray.train import RunConfig, ScalingConfig
    from ray.train.torch import TorchConfig, TorchTrainer

    from services.common.ray_runtime import connect

    ray = connect()
    control = _control_actor()
    config = {**config, "payload": ray.put((bundle, data)), "control": control}
    trainer = TorchTrainer(
        _worker_loop,
        train_loop_config=config,
        scaling_config=ScalingConfig(num_workers=workers, use_gpu=False, resources_per_worker={"CPU": 1}),
        torch_config=TorchConfig(backend="gloo"),
        run_config=RunConfig(name=f"ifr-br-{time.time_ns()}"),
    )
    failure: list[BaseException] = []

    def fit() -> None:
        try:
            trainer.fit()
        except BaseException as exc:  # surfaced to the caller below
            failure.append(exc)

    thread = threading.Thread(target=fit, name="ray-train-driver", daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(timeout=0.5)
        for report in ray.get(control.take_reports.remote()):
            on_report(report)
        if should_stop is not None and should_stop():
            control.request_stop.remote()
    for report in ray.get(control.take_reports.remote()):
        on_report(report)
    if failure:
        raise RuntimeError(f"the Ray Train workers failed: {failure[0]}") from failure[0]
    return ray.get(control.get_result.remote())


def train_br_parallel(
    bundle: ModelBundle,
    data: TrainingData,
    *,
    workers: int,
    epochs: int,
    seed: int,
    scenes_per_step: int = 1,
    batch_size: int | None = None,
    precision: str = "float32",
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    on_epoch: Callable[[EpochReport], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    threads_per_worker: int = 1,
) -> list[EpochReport]:
    """``train_br`` on ``workers`` Ray Train workers of the configured cluster; updates ``bundle``
    in place (unless stopped before the end, then it is left as it was) -> one report per epoch."""
    if workers < 2:
        raise ValueError(f"train_br_parallel needs >= 2 workers, got {workers}")
    reports: list[EpochReport] = []

    def on_report(raw: dict[str, Any]) -> None:
        reports.append(EpochReport(**raw))
        if on_epoch is not None:
            on_epoch(reports[-1])

    config = {
        "epochs": epochs, "seed": seed, "scenes_per_step": scenes_per_step, "batch_size": batch_size,
        "precision": resolve_precision(precision), "lr": lr, "weight_decay": weight_decay,
        "threads": threads_per_worker,
    }  # fmt: skip
    result = _fit_on_ray(bundle, data, workers, config, on_report, should_stop)
    if isinstance(result, bytes):
        _load_state(bundle, result)
        bundle.trained = bundle.trained or bool(reports)
    return reports


def first_step_gradients(bundle: ModelBundle, data: TrainingData, *, workers: int, seed: int) -> dict[str, Tensor]:
    """The all-reduced gradients of the first BR step on ``workers`` workers (what the tests compare
    with one process)."""
    config = {
        "epochs": 0, "seed": seed, "scenes_per_step": 1, "batch_size": None, "precision": "float32",
        "lr": 1e-3, "weight_decay": 0.0, "threads": 1, "gradients_of_first_step": True,
    }  # fmt: skip
    return _fit_on_ray(bundle, data, workers, config, lambda _: None, None)
