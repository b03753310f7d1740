"""Training of BR-Prior-Net and SR-Net on explored trajectories (docs/reference.md, Replay and loops).

Pure functions over in-memory data (`TrainingData`): the job worker feeds them from Redis, reports
progress through `on_epoch`, stops them through `should_stop`, and saves the bundle. Deterministic
for a seed.

Where the CPU time goes, and why it is spent this way: a BR step takes every observed pair of
`scenes_per_step` scenes and encodes each distinct cloud among them once, so one encoding buys all
of an object's pairs (the paper's 64-pair batches re-encode objects per batch). SR trains on the
features of the BR encoder, frozen: they are computed once per job (one forward pass over the
pool instead of a backward pass through PointNet++ every step), and the R^b that SR's edges start
from stays the one BR-Prior-Net serves (the encoder is shared: SR's loss would otherwise move R^b
with no BR loss watching it).

With `shares` > 1 a BR step's distinct clouds are split into that many shares, each run through
the set-abstraction levels and back-propagated by its own single-threaded worker, while the
encoder's head and the pair head see the whole step. The levels' BatchNorm statistics are gathered
across the workers at every layer (services/nets/synced_norm.py), so a step in shares is the step in one
batch up to float rounding. Why workers at all: intra-op threads meet at the end of every small op,
which costs dearly when the idle one has gone to sleep (the training worker's threads now spin a
bounded while instead: jobs/runner.py). Measured on 2 cores with sleeping threads (README, Speed):
BR steps in shares x0.84 of one batch, the default schedule x0.91 (1,116 s against 1,011 s), so the
default is 1; with spinning threads one batch keeps both cores busy (shares not remeasured).
Without the synchronisation (ghost BatchNorm, each share normalised alone) held-out accuracy fell
(R^b AP 0.573 -> 0.332 at equal data; bench/bench_shares_accuracy.py).
"""

from __future__ import annotations

import concurrent.futures
import copy
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import partial
from typing import Any, TypeVar

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from services.model.bundle import ModelBundle
from services.model.datasets import (
    CloudPool,
    Episode,
    SceneRows,
    TrainingData,
    Trajectory,
    scene_steps,
    sr_batch,
)
from services.nets.edges import edges_from_config, write_observed_rows
from services.nets.fast import FastEncoder, ObjectShards, bf16_supported
from services.nets.pointnet2 import PointNet2Encoder, SetAbstraction
from services.nets.synced_norm import NormGroup, SyncedNorm, ordered_sum

__all__ = [
    "PRECISIONS",
    "EpochReport",
    "TrainingData",
    "Trajectory",
    "resolve_precision",
    "train_br",
    "train_sr",
    "weighted_bce",
]

PRECISIONS = ("auto", "float32", "bfloat16")


def resolve_precision(precision: str) -> str:
    """ "auto" -> "bfloat16" where the CPU multiplies bfloat16 natively (AMX / AVX512-BF16), else
    "float32": emulated bfloat16 autocast trains the CPU preset about 6x slower than float32 (35 against
    227 objects/s, bench/bench_precision.py on an AVX2-only EPYC), native bfloat16 about 1.5x faster."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    if precision != "auto":
        return precision
    return "bfloat16" if bf16_supported() else "float32"


@dataclass
class EpochReport:
    stage: str  # "br" | "sr"
    epoch: int  # 1-based
    epochs: int
    loss: float  # mean training loss of the epoch
    heldout_precision: float  # at tau on held-out observed rows; 0.0 when undefined
    heldout_recall: float

    @property
    def heldout_f1(self) -> float:
        p, r = self.heldout_precision, self.heldout_recall
        return 2 * p * r / (p + r) if p + r > 0 else 0.0


def weighted_bce(logits: Tensor, target: Tensor, pos_weight: float, mask: Tensor | None = None) -> Tensor:
    """BCE with positives weighted by pos_weight, averaged over entries (or over mask's True ones)."""
    loss = F.binary_cross_entropy_with_logits(
        logits, target, pos_weight=torch.tensor(pos_weight, dtype=logits.dtype), reduction="none"
    )
    if mask is None:
        return loss.mean()
    return (loss * mask).sum() / mask.sum().clamp(min=1)


def _precision_recall(counts: Tensor) -> tuple[float, float]:
    tp, fp, fn = counts.tolist()
    return (tp / (tp + fp) if tp + fp > 0 else 0.0), (tp / (tp + fn) if tp + fn > 0 else 0.0)


def _counts(prob: Tensor, target: Tensor, tau: float) -> Tensor:
    """-> [tp, fp, fn] of (prob > tau) against 0/1 target."""
    pred = prob > tau
    pos = target > 0.5
    return torch.tensor([(pred & pos).sum(), (pred & ~pos).sum(), (~pred & pos).sum()], dtype=torch.float64)


@torch.no_grad()
def pool_features(
    bundle: ModelBundle, pool: CloudPool, clouds: Tensor | None = None, workers: ObjectShards | None = None
) -> Tensor:
    """Eval-mode features of pool clouds (all, or `clouds` [U'] long) -> [U or U', F] float32,
    split over `workers` if given."""
    bundle.br.eval()
    enc = FastEncoder(bundle.br.encoder, dtype=torch.float32)
    rows = torch.arange(pool.size) if clouds is None else clouds
    if workers is None:
        return enc(pool.xyz[rows], pool.nbhd.select(rows))

    def encode(part: Tensor) -> Tensor:
        return enc(pool.xyz[part], pool.nbhd.select(part))

    futures = [workers.pool.submit(encode, part) for part in torch.tensor_split(rows, workers.n) if part.numel()]
    return torch.cat([f.result() for f in futures])


def _pairs(scenes: list[SceneRows], offsets: list[int]) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Every observed pair of a step's scenes: (trigger, responder) as rows of the step's object
    list (scene k's objects start at offsets[k]), same-object flags and targets, each [P]."""
    trig, resp, target = [], [], []
    for scene, off in zip(scenes, offsets, strict=True):
        m, n = scene.obs.shape
        trig.append(scene.rows.repeat_interleave(n) + off)
        resp.append(torch.arange(n).repeat(m) + off)
        target.append(scene.obs.reshape(-1))
    t, r = torch.cat(trig), torch.cat(resp)
    return t, r, t == r, torch.cat(target)


def _br_loss(
    bundle: ModelBundle, pool: CloudPool, scenes: list[SceneRows], precision: str, pairs: Tensor, shares: _Shares | None
) -> float:
    """Weighted BCE of one optimiser step and its gradients; `pairs` [P'] selects among the step's
    observed pairs. -> the loss."""
    offsets = np.cumsum([0] + [s.n for s in scenes[:-1]]).tolist()
    objects = torch.cat([s.clouds for s in scenes])
    trig, resp, same, target = (x[pairs] for x in _pairs(scenes, offsets))
    used = torch.unique(torch.cat([trig, resp]))
    clouds, inverse = torch.unique(objects[used], return_inverse=True)  # each distinct cloud once
    slot = torch.full((objects.shape[0],), -1, dtype=torch.long)
    slot[used] = inverse

    def loss_of(feats: Tensor) -> Tensor:
        logits = bundle.br.head(feats[slot[trig]], feats[slot[resp]], same)
        return weighted_bce(logits, target, bundle.config.pos_weight)

    # a step of fewer than two clouds per share runs as one batch: BatchNorm needs two values per share
    if shares is None or clouds.shape[0] < 2 * shares.n:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16"):
            feats = bundle.br.encode(pool.xyz[clouds], pool.nbhd.select(clouds))
        loss = loss_of(feats.float())
        loss.backward()
        return loss.item()
    return shares.step(pool, clouds, precision, loss_of)


class _Shares:
    """BR steps split over n single-threaded workers by cloud (see the module docstring).

    Each worker runs its own view of the encoder's set-abstraction levels: the views share the
    parameters (so every optimiser step reaches them), and their BatchNorm layers are SyncedNorm
    views of the encoder's, which normalise with the statistics of the whole step. A step: the
    step's clouds are split into n shares in order (the statistics span the shares, so which cloud
    goes where does not matter); the workers run the levels on their shares; the encoder's head and
    the pair head run on all the step's objects at once; their loss is back-propagated to the pooled
    features; the workers back-propagate their shares to the levels' parameters; the gradients are
    summed in share order (deterministic). The result is the step in one batch, up to float rounding.
    """

    def __init__(self, encoder: PointNet2Encoder, n: int) -> None:
        self.n, self.encoder = n, encoder
        self.params = list(encoder.sa.parameters())
        self.group = NormGroup(n)
        self.views = [_synced_view(encoder, self.group, rank) for rank in range(n)]
        self.workers = ObjectShards(n)

    def step(self, pool: CloudPool, clouds: Tensor, precision: str, loss_of: Callable[[Tensor], Tensor]) -> float:
        parts = torch.tensor_split(clouds, self.n)

        def encode(k: int) -> Tensor:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16"):
                rows = parts[k]
                return self.views[k].pooled(pool.xyz[rows], pool.nbhd.select(rows)).float()

        feats = self._map(encode)
        leaves = [f.detach().requires_grad_(True) for f in feats]
        loss = loss_of(self.encoder.top(torch.cat(leaves)))
        loss.backward()  # the head's parameters and the features

        def backward(k: int) -> tuple[Tensor, ...]:
            return torch.autograd.grad(feats[k], self.params, leaves[k].grad)

        for p, *grads in zip(self.params, *self._map(backward), strict=True):
            total = ordered_sum(grads)
            p.grad = total if p.grad is None else p.grad + total
        return loss.item()

    def _map(self, fn: Callable[[int], Any]) -> list[Any]:
        """fn(k) for every share at once; a failing share aborts the others' waits at the norms."""

        def run(k: int) -> Any:
            try:
                return fn(k)
            except BaseException:
                self.group.abort()
                raise

        futures = [self.workers.pool.submit(run, k) for k in range(self.n)]
        concurrent.futures.wait(futures)
        errors = [e for e in (f.exception() for f in futures) if e is not None]
        if errors:
            self.group.reset()  # the barrier is broken: ready it for the next step
            # the cause, not the others' broken barrier
            raise next((e for e in errors if not isinstance(e, threading.BrokenBarrierError)), errors[0])
        return [f.result() for f in futures]

    def close(self) -> None:
        self.workers.close()


def _synced_view(encoder: PointNet2Encoder, group: NormGroup, rank: int) -> PointNet2Encoder:
    """A copy of encoder sharing its parameters, whose set-abstraction BatchNorm layers are
    SyncedNorm views of encoder's own (rank `rank` of `group`)."""
    view = _sharing_parameters(encoder)
    for mine, theirs in zip(view.sa, encoder.sa, strict=True):
        assert isinstance(mine, SetAbstraction) and isinstance(theirs, SetAbstraction)
        mine.bns = torch.nn.ModuleList(SyncedNorm(bn, group, rank) for bn in theirs.bns)  # type: ignore[arg-type]
    return view.train()


_M = TypeVar("_M", bound=torch.nn.Module)


def _sharing_parameters(module: _M) -> _M:
    """A deep copy of module whose parameters are module's own (buffers stay copies)."""
    twin = copy.deepcopy(module)
    for name, sub in module.named_modules():
        target = twin.get_submodule(name) if name else twin
        for key, param in sub._parameters.items():
            target._parameters[key] = param
    return twin


def _br_heldout(
    bundle: ModelBundle, pool: CloudPool, scenes: list[SceneRows], shares: _Shares | None
) -> tuple[float, float]:
    clouds = torch.unique(torch.cat([s.clouds for s in scenes]))
    feats = pool_features(bundle, pool, clouds, None if shares is None else shares.workers)
    slot = torch.full((pool.size,), -1, dtype=torch.long)
    slot[clouds] = torch.arange(clouds.shape[0])
    counts = torch.zeros(3, dtype=torch.float64)
    with torch.no_grad():
        for s in scenes:
            if s.rows.numel():
                prob = torch.sigmoid(bundle.br.pairs(feats[slot[s.clouds]]))[s.rows]
                counts += _counts(prob, s.obs, bundle.config.tau)
    return _precision_recall(counts)


def _fit(
    stage: str,
    net: torch.nn.Module,
    opt: torch.optim.Optimizer,
    epochs: int,
    batches: Callable[[], Iterable[Callable[[], float]]],
    heldout: Callable[[], tuple[float, float]],
    on_epoch: Callable[[EpochReport], None] | None,
    should_stop: Callable[[], bool] | None,
) -> list[EpochReport]:
    """The epoch loop shared by both stages: batches() yields one closure per step, which computes
    the step's loss and its gradients and returns the loss."""
    reports: list[EpochReport] = []
    for epoch in range(1, epochs + 1):
        net.train()
        losses: list[float] = []
        for loss_fn in batches():
            if should_stop is not None and should_stop():
                net.eval()
                return reports
            opt.zero_grad(set_to_none=True)
            losses.append(loss_fn())
            opt.step()
        net.eval()
        pr = heldout()
        reports.append(EpochReport(stage, epoch, epochs, float(np.mean(losses)) if losses else float("nan"), *pr))
        if on_epoch is not None:
            on_epoch(reports[-1])
    return reports


def _data(bundle: ModelBundle, data: TrainingData | list[Trajectory]) -> TrainingData:
    return data if isinstance(data, TrainingData) else TrainingData.build(data, bundle.config)


def train_br(
    bundle: ModelBundle,
    data: TrainingData | list[Trajectory],
    *,
    epochs: int,
    seed: int,
    scenes_per_step: int = 1,
    batch_size: int | None = None,
    precision: str = "float32",
    shares: int = 1,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    on_epoch: Callable[[EpochReport], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[EpochReport]:
    """Train BR-Prior-Net on all observed rows (r^b_ij -> e_ij) in place; -> one report per epoch.

    One optimiser step per `scenes_per_step` scenes, on all their observed pairs (or chunks of at
    most `batch_size` pairs, each its own step); `precision` "bfloat16" runs the encoder under CPU
    autocast; `shares` workers encode a step's clouds (1: the calling thread alone; see the module
    docstring). Stops early (before the next step) when should_stop() is true; that epoch is not
    reported.
    """
    if shares < 1:
        raise ValueError(f"shares must be >= 1, got {shares}")
    precision = resolve_precision(precision)
    data = _data(bundle, data)
    rng = np.random.default_rng(seed)

    workers = _Shares(bundle.br.encoder, shares) if shares > 1 else None

    def batches() -> Iterator[Callable[[], float]]:
        for scenes in scene_steps(data.scenes, scenes_per_step, rng):
            total = sum(s.rows.numel() * s.n for s in scenes)
            order = torch.from_numpy(rng.permutation(total))
            for chunk in torch.tensor_split(order, max(1, -(-total // (batch_size or total)))):
                if chunk.numel() >= 2:  # BatchNorm needs two
                    yield partial(_br_loss, bundle, data.pool, scenes, precision, chunk, workers)

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        opt = torch.optim.Adam(bundle.br.parameters(), lr=lr, weight_decay=weight_decay)
        held = partial(_br_heldout, bundle, data.pool, data.held_scenes, workers)
        threads = torch.get_num_threads()
        try:
            if workers is not None:  # the workers do the heavy part; the rest is small ops, best on one thread
                torch.set_num_threads(1)
            reports = _fit("br", bundle.br, opt, epochs, batches, held, on_epoch, should_stop)
        finally:
            torch.set_num_threads(threads)
            if workers is not None:
                workers.close()
    bundle.trained = bundle.trained or bool(reports)
    return reports


@dataclass
class _SRGraphs:
    """What SR training needs of an episode: frozen BR outputs and the batch of prefix graphs."""

    feats: Tensor  # [N, F]
    centres: Tensor
    scales: Tensor
    edges: Tensor  # [m, N, N] initial edges with the first t rows written in (graph t)
    supervised: Tensor  # [m, N, N] bool
    target: Tensor  # [m, N, N]


@torch.no_grad()
def _sr_graphs(bundle: ModelBundle, feats: Tensor, episodes: list[Episode]) -> list[_SRGraphs]:
    out = []
    for ep in episodes:
        m, n = ep.obs.shape
        f = feats[ep.clouds]
        rb = torch.sigmoid(bundle.br.pairs(f))
        written, supervised, rows_full = sr_batch(ep)
        prior = edges_from_config(rb, ep.centres, bundle.config)
        edges = write_observed_rows(prior.expand(m, n, n), written, rows_full.expand(m, n, n))
        sup = supervised[:, :, None].expand(m, n, n)
        out.append(_SRGraphs(f, ep.centres, ep.scales, edges, sup, rows_full.expand(m, n, n)))
    return out


def _sr_logits(bundle: ModelBundle, g: _SRGraphs) -> Tensor:
    m = g.edges.shape[0]
    return bundle.sr(g.feats.expand(m, -1, -1), g.centres.expand(m, -1, -1), g.scales.expand(m, -1), g.edges)


def _sr_loss(bundle: ModelBundle, g: _SRGraphs) -> float:
    loss = weighted_bce(_sr_logits(bundle, g), g.target, bundle.config.pos_weight, g.supervised)
    loss.backward()
    return loss.item()


@torch.no_grad()
def _sr_heldout(bundle: ModelBundle, graphs: list[_SRGraphs]) -> tuple[float, float]:
    bundle.sr.eval()
    counts = torch.zeros(3, dtype=torch.float64)
    for g in graphs:
        prob = torch.sigmoid(_sr_logits(bundle, g))
        counts += _counts(prob[g.supervised], g.target[g.supervised], bundle.config.tau)
    return _precision_recall(counts)


def train_sr(
    bundle: ModelBundle,
    data: TrainingData | list[Trajectory],
    *,
    epochs: int,
    seed: int,
    shares: int = 1,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    on_epoch: Callable[[EpochReport], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[EpochReport]:
    """Train SR-Net in place on SR-Prior and SR-Posterior targets, one episode per step; `shares`
    single-threaded workers compute the frozen features.

    The BR net is frozen (see the module docstring): its features and prior are computed once. Per
    episode one batch of m graphs: graph 0 has no rows written (SR-Prior target: every observed
    row), graph t the rows of the first t interactions (SR-Posterior target: rows t+1..m). Edges
    follow the config's edge init; BCE with positives weighted by config.pos_weight.
    """
    data = _data(bundle, data)
    workers = ObjectShards(shares) if shares > 1 else None
    try:
        feats = pool_features(bundle, data.pool, workers=workers)
    finally:
        if workers is not None:
            workers.close()
    train, held = _sr_graphs(bundle, feats, data.episodes), _sr_graphs(bundle, feats, data.held_episodes)
    rng = np.random.default_rng(seed)

    def batches() -> Iterator[Callable[[], float]]:
        for k in rng.permutation(len(train)):
            yield partial(_sr_loss, bundle, train[int(k)])

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        opt = torch.optim.Adam(bundle.sr.parameters(), lr=lr, weight_decay=weight_decay)
        reports = _fit("sr", bundle.sr, opt, epochs, batches, partial(_sr_heldout, bundle, held), on_epoch, should_stop)
    bundle.trained = bundle.trained or bool(reports)
    return reports
