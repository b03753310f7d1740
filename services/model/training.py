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

With `train_workers` > 1 (a job's setting, on a Ray cluster) BR runs data-parallel on Ray Train
workers, each step the same step as here up to float rounding: services/model/parallel.py.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import partial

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
from services.nets.fast import FastEncoder, bf16_supported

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
def pool_features(bundle: ModelBundle, pool: CloudPool, clouds: Tensor | None = None) -> Tensor:
    """Eval-mode features of pool clouds (all, or `clouds` [U'] long) -> [U or U', F] float32."""
    bundle.br.eval()
    enc = FastEncoder(bundle.br.encoder, dtype=torch.float32)
    rows = torch.arange(pool.size) if clouds is None else clouds
    return enc(pool.xyz[rows], pool.nbhd.select(rows))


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


def _br_loss(bundle: ModelBundle, pool: CloudPool, scenes: list[SceneRows], precision: str, pairs: Tensor) -> float:
    """Weighted BCE of one optimiser step and its gradients; `pairs` [P'] selects among the step's
    observed pairs. -> the loss."""
    offsets = np.cumsum([0] + [s.n for s in scenes[:-1]]).tolist()
    objects = torch.cat([s.clouds for s in scenes])
    trig, resp, same, target = (x[pairs] for x in _pairs(scenes, offsets))
    used = torch.unique(torch.cat([trig, resp]))
    clouds, inverse = torch.unique(objects[used], return_inverse=True)  # each distinct cloud once
    slot = torch.full((objects.shape[0],), -1, dtype=torch.long)
    slot[used] = inverse

    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16"):
        feats = bundle.br.encode(pool.xyz[clouds], pool.nbhd.select(clouds)).float()
    loss = weighted_bce(bundle.br.head(feats[slot[trig]], feats[slot[resp]], same), target, bundle.config.pos_weight)
    loss.backward()
    return loss.item()


def _br_heldout(bundle: ModelBundle, pool: CloudPool, scenes: list[SceneRows]) -> tuple[float, float]:
    clouds = torch.unique(torch.cat([s.clouds for s in scenes]))
    feats = pool_features(bundle, pool, clouds)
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
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    on_epoch: Callable[[EpochReport], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[EpochReport]:
    """Train BR-Prior-Net on all observed rows (r^b_ij -> e_ij) in place; -> one report per epoch.

    One optimiser step per `scenes_per_step` scenes, on all their observed pairs (or chunks of at
    most `batch_size` pairs, each its own step); `precision` "bfloat16" runs the encoder under CPU
    autocast. Stops early (before the next step) when should_stop() is true; that epoch is not
    reported.
    """
    precision = resolve_precision(precision)
    data = _data(bundle, data)
    rng = np.random.default_rng(seed)

    def batches() -> Iterator[Callable[[], float]]:
        for scenes in scene_steps(data.scenes, scenes_per_step, rng):
            total = sum(s.rows.numel() * s.n for s in scenes)
            order = torch.from_numpy(rng.permutation(total))
            for chunk in torch.tensor_split(order, max(1, -(-total // (batch_size or total)))):
                if chunk.numel() >= 2:  # BatchNorm needs two
                    yield partial(_br_loss, bundle, data.pool, scenes, precision, chunk)

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        opt = torch.optim.Adam(bundle.br.parameters(), lr=lr, weight_decay=weight_decay)
        held = partial(_br_heldout, bundle, data.pool, data.held_scenes)
        reports = _fit("br", bundle.br, opt, epochs, batches, held, on_epoch, should_stop)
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
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    on_epoch: Callable[[EpochReport], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[EpochReport]:
    """Train SR-Net in place on SR-Prior and SR-Posterior targets, one episode per step.

    The BR net is frozen (see the module docstring): its features and prior are computed once. Per
    episode one batch of m graphs: graph 0 has no rows written (SR-Prior target: every observed
    row), graph t the rows of the first t interactions (SR-Posterior target: rows t+1..m). Edges
    follow the config's edge init; BCE with positives weighted by config.pos_weight.
    """
    data = _data(bundle, data)
    feats = pool_features(bundle, data.pool)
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
