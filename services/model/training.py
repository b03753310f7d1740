"""Training of BR-Prior-Net and SR-Net on explored trajectories (reference notes §3).

Pure functions over in-memory data: the job runner feeds them from Redis, reports progress through
`on_epoch`, stops them through `should_stop`, and saves the bundle. Deterministic for a seed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import partial

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from services.model.datasets import (
    SceneTensors,
    Trajectory,
    br_batches,
    heldout_split,
    sr_batch,
    to_tensors,
)
from services.model.nets.br_prior import BRPriorNet
from services.model.nets.bundle import ModelBundle
from services.model.nets.edges import edges_from_config, write_observed_rows
from services.model.nets.fast import FastEncoder

__all__ = ["EpochReport", "Trajectory", "train_br", "train_sr", "weighted_bce"]


@dataclass
class EpochReport:
    stage: str  # "br" | "sr"
    epoch: int  # 1-based
    epochs: int
    loss: float  # mean training loss of the epoch
    heldout_precision: float  # at tau on held-out observed rows; 0.0 when undefined
    heldout_recall: float


def weighted_bce(logits: Tensor, target: Tensor, pos_weight: float, mask: Tensor | None = None) -> Tensor:
    """BCE with positives weighted by pos_weight, averaged over entries (or over mask's True ones)."""
    loss = F.binary_cross_entropy_with_logits(
        logits, target, pos_weight=torch.tensor(pos_weight, dtype=logits.dtype), reduction="none"
    )
    if mask is None:
        return loss.mean()
    return (loss * mask).sum() / mask.sum().clamp(min=1)


def _precision_recall(tp: float, fp: float, fn: float) -> tuple[float, float]:
    precision = tp / (tp + fp) if tp + fp > 0 else 0.0
    recall = tp / (tp + fn) if tp + fn > 0 else 0.0
    return precision, recall


def _counts(prob: Tensor, target: Tensor, tau: float) -> Tensor:
    """-> [tp, fp, fn] of (prob > tau) against 0/1 target."""
    pred = prob > tau
    pos = target > 0.5
    return torch.tensor([(pred & pos).sum(), (pred & ~pos).sum(), (~pred & pos).sum()], dtype=torch.float64)


def _split(trajectories: list[Trajectory], bundle: ModelBundle) -> tuple[list[SceneTensors], list[SceneTensors]]:
    if not trajectories:
        raise ValueError("no trajectories to train on")
    scenes = [to_tensors(t, bundle.config) for t in trajectories]
    train_ids, held_ids = heldout_split(trajectories)
    if not any(scenes[k].rows.numel() and scenes[k].n >= 2 for k in train_ids):
        raise ValueError("no observed rows of scenes with two or more objects to train on")
    held = [scenes[k] for k in held_ids] or [scenes[k] for k in train_ids]
    return [scenes[k] for k in train_ids], held


def _br_logits(net: BRPriorNet, scene: SceneTensors, trig: Tensor, resp: Tensor) -> Tensor:
    """Encode the batch's distinct objects once, then the pair head. -> logits [P]."""
    objs, inverse = torch.unique(torch.cat([trig, resp]), return_inverse=True)
    feats = net.encode(scene.xyz[objs], scene.nbhd.select(objs))
    p = trig.shape[0]
    return net.head(feats[inverse[:p]], feats[inverse[p:]], trig == resp)


def _br_loss(net: BRPriorNet, scene: SceneTensors, trig: Tensor, resp: Tensor, target: Tensor, pw: float) -> Tensor:
    return weighted_bce(_br_logits(net, scene, trig, resp), target, pw)


@torch.no_grad()
def _br_heldout(bundle: ModelBundle, scenes: list[SceneTensors]) -> tuple[float, float]:
    bundle.br.eval()
    enc = FastEncoder(bundle.br.encoder, dtype=torch.float32)
    counts = torch.zeros(3, dtype=torch.float64)
    for s in scenes:
        if s.rows.numel():
            prob = torch.sigmoid(bundle.br.pairs(enc(s.xyz, s.nbhd)))[s.rows]
            counts += _counts(prob, s.obs, bundle.config.tau)
    return _precision_recall(*counts.tolist())


def _fit(
    stage: str,
    net: torch.nn.Module,
    opt: torch.optim.Optimizer,
    epochs: int,
    batches: Callable[[], Iterable[Callable[[], Tensor]]],
    heldout: Callable[[], tuple[float, float]],
    on_epoch: Callable[[EpochReport], None] | None,
    should_stop: Callable[[], bool] | None,
) -> list[EpochReport]:
    """The epoch loop shared by both stages: batches() yields one loss closure per step."""
    reports: list[EpochReport] = []
    for epoch in range(1, epochs + 1):
        net.train()
        losses: list[float] = []
        for loss_fn in batches():
            if should_stop is not None and should_stop():
                net.eval()
                return reports
            loss = loss_fn()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses.append(loss.item())
        net.eval()
        reports.append(_report(stage, epoch, epochs, losses, heldout(), on_epoch))
    return reports


def train_br(
    bundle: ModelBundle,
    trajectories: list[Trajectory],
    *,
    epochs: int,
    seed: int,
    batch_size: int = 64,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    on_epoch: Callable[[EpochReport], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[EpochReport]:
    """Train BR-Prior-Net on all observed rows (r^b_ij -> e_ij) in place; -> one report per epoch.

    Batches hold up to batch_size observed pairs of one scene, whose objects are encoded once.
    Stops early (before the next batch) when should_stop() is true; that epoch is not reported.
    """
    train, held = _split(trajectories, bundle)
    net, cfg = bundle.br, bundle.config
    rng = np.random.default_rng(seed)

    def batches() -> Iterator[Callable[[], Tensor]]:
        for scene, trig, resp, target in br_batches(train, batch_size, rng):
            if trig.shape[0] >= 2 and torch.unique(torch.cat([trig, resp])).numel() >= 2:  # BatchNorm needs 2
                yield partial(_br_loss, net, scene, trig, resp, target, cfg.pos_weight)

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
        reports = _fit("br", net, opt, epochs, batches, lambda: _br_heldout(bundle, held), on_epoch, should_stop)
    bundle.trained = bundle.trained or bool(reports)
    return reports


def _report(stage, epoch, epochs, losses, pr, on_epoch) -> EpochReport:
    rep = EpochReport(stage, epoch, epochs, float(np.mean(losses)) if losses else float("nan"), pr[0], pr[1])
    if on_epoch is not None:
        on_epoch(rep)
    return rep


@dataclass
class _SRScene:
    """What SR training needs of a scene: frozen BR outputs and the batch of prefix graphs."""

    feats: Tensor  # [N, F]
    centres: Tensor
    scales: Tensor
    edges: Tensor  # [m, N, N] initial edges with the first t rows written in (graph t)
    supervised: Tensor  # [m, N, N] bool
    target: Tensor  # [m, N, N]


@torch.no_grad()
def _sr_scenes(bundle: ModelBundle, scenes: list[SceneTensors]) -> list[_SRScene]:
    bundle.br.eval()
    enc = FastEncoder(bundle.br.encoder, dtype=torch.float32)
    out = []
    for s in scenes:
        m, n = s.obs.shape
        if m == 0:
            continue
        feats = enc(s.xyz, s.nbhd)
        rb = torch.sigmoid(bundle.br.pairs(feats))
        written, supervised, rows_full = sr_batch(s)
        prior = edges_from_config(rb, s.centres, bundle.config)
        edges = write_observed_rows(prior.expand(m, n, n), written, rows_full.expand(m, n, n))
        sup = supervised[:, :, None].expand(m, n, n)
        out.append(_SRScene(feats, s.centres, s.scales, edges, sup, rows_full.expand(m, n, n)))
    return out


def _sr_logits(bundle: ModelBundle, sc: _SRScene) -> Tensor:
    m = sc.edges.shape[0]
    return bundle.sr(sc.feats.expand(m, -1, -1), sc.centres.expand(m, -1, -1), sc.scales.expand(m, -1), sc.edges)


def _sr_loss(bundle: ModelBundle, sc: _SRScene) -> Tensor:
    return weighted_bce(_sr_logits(bundle, sc), sc.target, bundle.config.pos_weight, sc.supervised)


@torch.no_grad()
def _sr_heldout(bundle: ModelBundle, scenes: list[_SRScene]) -> tuple[float, float]:
    bundle.sr.eval()
    counts = torch.zeros(3, dtype=torch.float64)
    for sc in scenes:
        prob = torch.sigmoid(_sr_logits(bundle, sc))
        counts += _counts(prob[sc.supervised], sc.target[sc.supervised], bundle.config.tau)
    return _precision_recall(*counts.tolist())


def train_sr(
    bundle: ModelBundle,
    trajectories: list[Trajectory],
    *,
    epochs: int,
    seed: int,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    on_epoch: Callable[[EpochReport], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[EpochReport]:
    """Train SR-Net in place on SR-Prior and SR-Posterior targets, one scene per step.

    The BR net is frozen: its features and prior are computed once. Per trajectory one batch of m
    graphs: graph 0 has no rows written (SR-Prior target: every observed row), graph t the rows of
    the first t interactions (SR-Posterior target: rows t+1..m). Edges follow the config's edge
    init; BCE with positives weighted by config.pos_weight.
    """
    train_t, held_t = _split(trajectories, bundle)
    train, held = _sr_scenes(bundle, train_t), _sr_scenes(bundle, held_t)
    net = bundle.sr
    rng = np.random.default_rng(seed)

    def batches() -> Iterator[Callable[[], Tensor]]:
        for k in rng.permutation(len(train)):
            sc = train[int(k)]
            yield partial(_sr_loss, bundle, sc)

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
        reports = _fit("sr", net, opt, epochs, batches, lambda: _sr_heldout(bundle, held), on_epoch, should_stop)
    bundle.trained = bundle.trained or bool(reports)
    return reports
