"""Model-service networks: the fast CPU path against a straightforward eager port, in one run.

    .venv/bin/python bench/bench_model.py [--objects 70] [--repeats 7] [--threads 2] [--preset cpu|paper] [--bundle DIR]

Prints (a) scene prior for one scene (encode + N^2 pair head + SR-Net), reference vs fast, with a
breakdown; (b) a posterior update with features cached; (c) BR-Net training throughput in
objects/s; (d) accuracy of the fast path against the float32 reference. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.model.bundle import ModelBundle, load_bundle  # noqa: E402
from services.model.predictor import NeighbourhoodCache, Predictor  # noqa: E402
from services.model.training import weighted_bce  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402
from services.nets.edges import edges_from_config  # noqa: E402
from services.nets.fast import FastEncoder  # noqa: E402
from services.nets.pointnet2 import build_neighbourhoods, farthest_point_sample, index_points  # noqa: E402
from services.nets.reference import ReferenceEncoder  # noqa: E402


def scene(n: int, n_points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A synthetic room: unit-sized clouds of spheres, boxes, discs and rods; centres in metres."""
    rng = np.random.default_rng(seed)
    clouds = []
    for k in range(n):
        kind = k % 4
        p = rng.normal(size=(n_points, 3))
        if kind == 0:
            p /= np.linalg.norm(p, axis=1, keepdims=True)
        elif kind == 1:
            p = rng.uniform(-1, 1, (n_points, 3))
            axis = rng.integers(0, 3, n_points)
            p[np.arange(n_points), axis] = np.sign(p[np.arange(n_points), axis])
        elif kind == 2:
            p[:, 2] *= 0.02
            p[:, :2] /= np.maximum(np.linalg.norm(p[:, :2], axis=1, keepdims=True), 1.0)
        else:
            p[:, 1:] *= 0.03
            p[:, 0] = rng.uniform(-1, 1, n_points)
        p = p * rng.uniform(0.6, 1.0, 3)
        clouds.append((0.5 * p / np.abs(p).max()).astype(np.float32))
    centres = rng.uniform([0, 0, 0], [6, 6, 2.5], (n, 3)).astype(np.float32)
    return np.stack(clouds), centres, rng.uniform(0.1, 1.5, n).astype(np.float32)


def calibrated_bundle(config: NetConfig, points: np.ndarray) -> ModelBundle:
    """Random weights with BatchNorm statistics of real batches, so features have a real scale."""
    bundle = ModelBundle.random_init(config, seed=0)
    bns = [m for m in bundle.br.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    for m in bns:
        m.momentum = 1.0  # running stats := this batch's stats
    bundle.br.train()
    with torch.no_grad():
        bundle.br(torch.from_numpy(points[:16]))
    for m in bns:
        m.momentum = 0.1
    bundle.br.eval()
    return bundle


def timed(fn: Callable[[], object], repeats: int, warmup: int = 1) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def p50(xs: list[float]) -> float:
    return statistics.median(xs)


def sample_levels(xyz: torch.Tensor, config: NetConfig) -> torch.Tensor:
    """The FPS chain of every level alone (no ball query): -> the last level's centres [B, 3]."""
    for npoint in config.sa_npoints:
        xyz = index_points(xyz, farthest_point_sample(xyz, npoint))
    return xyz[:, 0]


def reference_scene_prior(bundle, ref: ReferenceEncoder, points, centres, scales, batch: int = 10):
    """The eager path: 1x1-conv encoder with on-the-fly FPS and grouping, then the pair head and SR
    net on explicitly concatenated pair inputs (N^2 rows), all float32."""
    with torch.no_grad():
        xyz = torch.from_numpy(points)
        feats = torch.cat([ref(xyz[s : s + batch]) for s in range(0, len(xyz), batch)])
        n = feats.shape[0]
        i, j = torch.meshgrid(torch.arange(n), torch.arange(n), indexing="ij")
        i, j = i.reshape(-1), j.reshape(-1)
        rb = torch.sigmoid(bundle.br.head(feats[i], feats[j], i == j)).view(n, n)
        c, s = torch.from_numpy(centres), torch.from_numpy(scales)
        edges = edges_from_config(rb, c, bundle.config)
        z = bundle.sr.embed(feats[None], c[None], s[None], edges[None])[0]
        x = torch.cat([z[i], z[j], edges.reshape(-1, 1)], dim=1)
        rs = torch.sigmoid(bundle.sr.dec_rest(torch.relu(bundle.sr.dec_first(x)))).view(n, n)
    return feats.numpy(), rb.numpy(), rs.numpy()


def br_train_step(bundle, encode: Callable[[torch.Tensor], torch.Tensor], xyz, opt) -> None:
    """One BR training step on all ordered pairs of a batch of objects (random 0/1 targets)."""
    feats = encode(xyz)
    logits = bundle.br.head.all_pairs(feats)
    target = (torch.rand(logits.shape, generator=torch.Generator().manual_seed(0)) < 0.1).float()
    loss = weighted_bce(logits, target, bundle.config.pos_weight)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def bench_training(bundle, points, batch: int, steps: int) -> tuple[float, float]:
    """Objects/s of BR training: eager reference (on-the-fly grouping, conv) vs ours (cached grouping)."""
    xyz = torch.from_numpy(points[:batch])
    nbhd = build_neighbourhoods(xyz, bundle.config)  # computed once per cloud in training
    bundle.br.train()
    ref = ReferenceEncoder.from_encoder(bundle.br.encoder).train()
    opt_ref = torch.optim.Adam([*ref.parameters(), *bundle.br.head.parameters()], lr=1e-5)
    t_ref = timed(lambda: br_train_step(bundle, ref, xyz, opt_ref), max(1, steps // 2), warmup=0)
    opt = torch.optim.Adam(bundle.br.parameters(), lr=1e-5)
    t_fast = timed(lambda: br_train_step(bundle, lambda x: bundle.br.encode(x, nbhd), xyz, opt), steps)
    bundle.br.eval()
    return batch / p50(t_ref), batch / p50(t_fast)


@dataclass
class Run:
    """What the sections share: the scene, the bundle and the outputs of (a) that (d) checks."""

    args: argparse.Namespace
    config: NetConfig
    bundle: ModelBundle
    points: np.ndarray
    centres: np.ndarray
    scales: np.ndarray
    ref_out: tuple = ()
    fast_out: tuple = ()
    pred: Predictor | None = None
    cache: NeighbourhoodCache = field(default_factory=NeighbourhoodCache)


def section_scene_prior(run: Run) -> None:
    """(a) reference vs fast scene prior for one scene, from point clouds to R^s."""
    args, config, bundle, points, centres, scales = (
        run.args,
        run.config,
        run.bundle,
        run.points,
        run.centres,
        run.scales,
    )
    ref = ReferenceEncoder.from_encoder(bundle.br.encoder).eval()
    ref_outs: list = []
    t_ref = timed(
        lambda: ref_outs.append(reference_scene_prior(bundle, ref, points, centres, scales)), args.ref_repeats, 0
    )
    run.ref_out = ref_outs[-1]
    pred = run.pred = Predictor(bundle, threads=args.threads, neighbourhoods=None)  # cold: sampling every call
    warm = Predictor(bundle, threads=args.threads, neighbourhoods=run.cache)
    outs: list = []

    def prior(p: Predictor) -> None:
        feats = p.encode(points)
        rb = p.binary_prior(feats)
        outs.append((feats, rb, p.scene_prior(feats, centres, scales, rb)))

    t_cold, t_warm = timed(lambda: prior(pred), args.repeats), timed(lambda: prior(warm), args.repeats)
    run.fast_out = outs[-1]
    xyz = torch.from_numpy(points)
    shards = pred.shards
    assert shards is not None
    t_nbhd = timed(lambda: shards.map(lambda x: build_neighbourhoods(x, config).centres[0], xyz), args.repeats)
    t_fps = timed(lambda: shards.map(partial(sample_levels, config=config), xyz), args.repeats)
    t_onecall = timed(lambda: pred.fast_encoder(xyz, build_neighbourhoods(xyz, config)), args.repeats)
    feats = run.fast_out[0]
    t_heads = timed(lambda: pred.scene_prior(feats, centres, scales, pred.binary_prior(feats)), args.repeats)
    t_mlp = p50(t_warm) - p50(t_heads)
    gflop = 3.36 * len(points)  # encoder MACs x 2 at the paper's widths (notes: ~3 GFLOP per object)
    print("\n(a) scene prior (encode + N^2 pair head + SR net), p50 seconds; target <= 0.5 s")
    print(f"  reference eager fp32          {p50(t_ref):8.3f}")
    print(f"  fast path, cold ({pred.precision})   {p50(t_cold):8.3f}   speed-up x{p50(t_ref) / p50(t_cold):.1f}")
    print(f"    neighbourhoods (FPS + ball query, sharded)  {p50(t_nbhd):.3f}")
    print(f"      of which FPS of every level               {p50(t_fps):.3f}")
    print(f"    encoder MLPs (+ cache look-up)              {t_mlp:.3f}  ({gflop / t_mlp:.0f} GFLOP/s eq.)")
    print(f"    pair head + SR net                          {p50(t_heads):.4f}")
    print(f"    the same encode as one call, 2 intra-op threads, no shards: {p50(t_onecall):.3f}")
    print(
        f"  fast, neighbourhoods cached   {p50(t_warm):8.3f}   speed-up x{p50(t_ref) / p50(t_warm):.1f}"
        "   (a cloud seen before, e.g. under another model version)"
    )
    for name in ("mixed", "float32"):
        other = Predictor(bundle, threads=args.threads, precision=name, neighbourhoods=run.cache)
        t_other = timed(partial(other.encode, points), args.repeats)
        print(f"    encode, neighbourhoods cached, precision {name:8s} {p50(t_other):.3f}")


def section_posterior(run: Run) -> None:
    """(b) one posterior update with features and R^b cached."""
    assert run.pred is not None
    feats, rb, _ = run.fast_out
    n = len(run.points)
    rng = np.random.default_rng(1)
    obs = {int(i): rng.random(n) < 0.05 for i in rng.choice(n, 7, replace=False)}
    t_post = timed(lambda: run.pred.posterior(feats, run.centres, run.scales, rb, obs), 200, warmup=5)  # type: ignore[union-attr]
    print("\n(b) posterior update, features cached, 7 observed rows; target < 10 ms")
    print(f"  p50 {p50(t_post) * 1e3:.2f} ms   p90 {np.percentile(t_post, 90) * 1e3:.2f} ms")


def section_training(run: Run) -> None:
    """(c) BR-Net training throughput, on a copy so the other sections keep their weights."""
    args = run.args
    ref_ops, fast_ops = bench_training(copy.deepcopy(run.bundle), run.points, args.train_batch, args.train_steps)
    print(f"\n(c) BR-Net training (fwd + bwd + Adam, batch of {args.train_batch} objects, all pairs), objects/s")
    print(f"  reference eager fp32   {ref_ops:7.2f}")
    print(f"  ours (cached groups)   {fast_ops:7.2f}   speed-up x{fast_ops / ref_ops:.1f}")


def section_accuracy(run: Run) -> None:
    """(d) the fast path against the float32 eager reference, with input jitter for scale."""
    (r_feats, r_rb, r_rs), (feats, rb, rs) = run.ref_out, run.fast_out
    xyz = torch.from_numpy(run.points)
    nbhd = build_neighbourhoods(xyz, run.config)
    f32 = FastEncoder(run.bundle.br.encoder, dtype=torch.float32)(xyz, nbhd).numpy()
    mixed = Predictor(run.bundle, precision="mixed", neighbourhoods=run.cache).encode(run.points)
    jitter = xyz + 1e-3 * torch.randn(xyz.shape, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        jittered = run.bundle.br.encoder(jitter, nbhd).numpy()
    scale = np.abs(r_feats).max()
    err = np.abs(feats - r_feats)
    print("\n(d) accuracy vs float32 reference (abs diff)")
    print(
        f"  features  fast bfloat16: max {err.max():.2e} ({err.max() / scale:.1%} of the largest feature"
        f" {scale:.2f}), mean {err.mean():.2e} (mean |feature| {np.abs(r_feats).mean():.3f})"
    )
    for name, f in (("mixed", mixed), ("float32", f32)):
        print(f"  features  fast {name}: max {np.abs(f - r_feats).max():.2e}, mean {np.abs(f - r_feats).mean():.2e}")
    print(
        f"  for scale, float32 features of clouds jittered by 0.001 (1 mm per metre): max"
        f" {np.abs(jittered - r_feats).max():.2e}, mean {np.abs(jittered - r_feats).mean():.2e}"
    )
    print(
        f"  R^b probabilities: max {np.abs(rb - r_rb).max():.2e}, mean {np.abs(rb - r_rb).mean():.2e};"
        f"  R^s probabilities: max {np.abs(rs - r_rs).max():.2e}"
    )
    tau, n2 = run.config.tau, len(run.points) ** 2
    print(
        f"  graph flips: R^s > tau={tau}: {int(((rs > tau) != (r_rs > tau)).sum())} of {n2};"
        f" R^b > 0.5: {int(((rb > 0.5) != (r_rb > 0.5)).sum())} of {n2}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--objects", type=int, default=70)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--ref-repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--train-batch", type=int, default=16)
    ap.add_argument("--train-steps", type=int, default=4)
    ap.add_argument("--preset", default="cpu", choices=["cpu", "paper"], help="ignored with --bundle")
    ap.add_argument("--bundle", type=Path, default=None, help="a saved bundle instead of a calibrated random init")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    config = load_bundle(args.bundle).config if args.bundle else NetConfig.preset(args.preset)
    points, centres, scales = scene(args.objects, config.n_points)
    bundle = load_bundle(args.bundle) if args.bundle else calibrated_bundle(config, points)
    print(
        f"# {args.objects} objects x {config.n_points} points, preset {args.preset}, {args.threads} threads, "
        f"torch {torch.__version__}, bundle {bundle.version}, load average {os.getloadavg()[0]:.2f}"
    )
    run = Run(args, config, bundle, points, centres, scales)
    for section in (section_scene_prior, section_posterior, section_training, section_accuracy):
        section(run)
    print(f"# load average at the end {os.getloadavg()[0]:.2f} (the machine is shared: figures vary with it)")


if __name__ == "__main__":
    main()
