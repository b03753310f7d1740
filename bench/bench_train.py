"""The default training schedule of one room type at CPU speed, measured on real benchmark scenes.

    .venv/bin/python bench/bench_train.py [--data-dir DIR] [--room bathroom] [--loops 5]
        [--interactions 1000] [--epochs 8] [--preset cpu] [--baseline paper] [--threads 2]
        [--precision float32] [--scenes-per-step 1] [--test-scenes 30] [--compare-wide LOOPS]

Loop k adds `--interactions` of replay (episodes of 10-15 objects picked at random in train scenes
picked at random, rows from the ground truth), then trains exactly what a model-service job does on
ALL replay so far: the data built (clouds pooled, neighbourhoods from the on-disk cache of earlier
loops), BR-Prior-Net on every observed row, SR-Net on prior and posterior targets, `--epochs` each,
starting from the previous loop's version. Prints per-loop time and objects/s (objects of the
step's scenes per second of BR training), the total, and the baseline preset's cost for the same
schedule estimated from a timed slice (a few BR steps and one pool encoding), as a ratio. Then
held-out F1 (at tau and at 0.5, of the SR-Prior graph and of R^b) and average precision on test
scenes of the room type, with float32 and with float16-rounded weights (what a shipped model serves).
`--compare-wide L` also trains the
preset and its twice-as-wide sibling (NetConfig.cpu_wide) from scratch on the first L loops' replay
and prints both held-out F1s. Figures, not assertions; note the load average printed.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.worker_openmp import as_training_worker  # noqa: E402
from services.env.benchmark.scene import Scene  # noqa: E402
from services.env.benchmark.store import BENCHMARK_VERSION, BenchmarkStore  # noqa: E402
from services.model.bundle import ModelBundle  # noqa: E402
from services.model.datasets import NeighbourhoodFiles, TrainingData, Trajectory  # noqa: E402
from services.model.shipped import halved  # noqa: E402
from services.model.training import pool_features, train_br, train_sr  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402
from services.nets.edges import edges_from_config  # noqa: E402


def episode(scene: Scene, rng: np.random.Generator, key: str, low: int = 10, high: int = 15) -> Trajectory:
    """Objects picked at random (10-15 of them), each row as the ground truth says."""
    adjacency = scene.adjacency()
    picked = rng.choice(scene.num_objects, size=min(scene.num_objects, int(rng.integers(low, high + 1))), replace=False)
    return Trajectory(
        f"{scene.scene_id}/{key}",
        scene.points,
        scene.centres,
        np.asarray(scene.scales, dtype=np.float32).reshape(-1),
        [(int(i), adjacency[i]) for i in picked],
    )


def replay_loops(store: BenchmarkStore, room: str, loops: int, per_loop: int, seed: int) -> list[list[Trajectory]]:
    """Per loop, episodes on random train scenes until `per_loop` interactions are spent."""
    rng = np.random.default_rng(seed)
    ids = [s.scene_id for s in store.list_scenes(room_type=room, split="train")]
    out = []
    for k in range(loops):
        spent, episodes = 0, []
        while spent < per_loop:
            scene = store.load(ids[int(rng.integers(len(ids)))])
            ep = episode(scene, rng, f"loop{k}-{len(episodes)}")
            ep.steps = ep.steps[: per_loop - spent]
            spent += len(ep.steps)
            episodes.append(ep)
        out.append(episodes)
    return out


@dataclass
class LoopFigures:
    loop: int
    interactions: int
    scenes: int
    clouds: int
    data_s: float
    br_s: float
    sr_s: float
    br_objects: int  # objects of the BR steps' scenes, all epochs

    @property
    def total_s(self) -> float:
        return self.data_s + self.br_s + self.sr_s


def train_loop(bundle: ModelBundle, trajs: list[Trajectory], files: NeighbourhoodFiles, args, loop: int) -> LoopFigures:
    started = time.perf_counter()
    data = TrainingData.build(trajs, bundle.config, files)
    data_s = time.perf_counter() - started
    started = time.perf_counter()
    train_br(
        bundle,
        data,
        epochs=args.epochs,
        seed=loop,
        scenes_per_step=args.scenes_per_step,
        precision=args.precision,
    )
    br_s = time.perf_counter() - started
    started = time.perf_counter()
    train_sr(bundle, data, epochs=args.epochs, seed=loop)
    sr_s = time.perf_counter() - started
    objects = sum(s.n for s in data.scenes if s.rows.numel()) * args.epochs
    return LoopFigures(
        loop, sum(len(t.steps) for t in trajs), len(data.scenes), data.pool.size, data_s, br_s, sr_s, objects
    )


def baseline_rates(config: NetConfig, trajs: list[Trajectory], args) -> tuple[float, float]:
    """Seconds per BR object (a few whole-scene steps) and per pooled cloud encoding, timed."""
    data = TrainingData.build(trajs, config)
    bundle = ModelBundle.random_init(config, seed=0)
    sub = TrainingData(data.pool, data.scenes[: args.slice_scenes], data.held_scenes[:1], [], [])
    started = time.perf_counter()
    train_br(bundle, sub, epochs=1, seed=0, scenes_per_step=args.scenes_per_step, precision=args.precision)
    br_per_object = (time.perf_counter() - started) / sum(s.n for s in sub.scenes)
    clouds = torch.arange(min(64, data.pool.size))
    started = time.perf_counter()
    pool_features(bundle, data.pool, clouds)
    return br_per_object, (time.perf_counter() - started) / clouds.numel()


def scene_probabilities(bundle: ModelBundle, scene: Scene) -> tuple[torch.Tensor, torch.Tensor]:
    """R^b and the SR-Prior R^s of a whole scene, [N, N] each."""
    scales = np.asarray(scene.scales, np.float32).reshape(-1)
    whole = Trajectory(scene.scene_id, scene.points, scene.centres, scales, [(0, scene.adjacency()[0])])
    data = TrainingData.build([whole], bundle.config)
    feats = pool_features(bundle, data.pool)[data.episodes[0].clouds]
    rb = torch.sigmoid(bundle.br.pairs(feats))
    centres = torch.from_numpy(np.asarray(scene.centres, np.float32))
    edges = edges_from_config(rb, centres, bundle.config)
    rs = torch.sigmoid(bundle.sr(feats[None], centres[None], torch.from_numpy(scales)[None], edges[None]))[0]
    return rb, rs


@torch.no_grad()
def heldout_f1(bundle: ModelBundle, scenes: list[Scene]) -> dict[str, float]:
    """F1 against the ground truth of whole test scenes, of R^b and the SR-Prior graph R^s, at tau
    (the service's decision) and at 0.5; and each one's average precision."""
    counts = {f"{name}@{t}": np.zeros(3) for name in ("rb", "rs") for t in (bundle.config.tau, 0.5)}
    ranked: dict[str, list[np.ndarray]] = {"rb": [], "rs": [], "truth": []}
    for scene in scenes:
        rb, rs = scene_probabilities(bundle, scene)
        truth = torch.from_numpy(scene.adjacency())
        ranked["rb"].append(rb.numpy().ravel())
        ranked["rs"].append(rs.numpy().ravel())
        ranked["truth"].append(truth.numpy().ravel())
        for key in counts:
            name, t = key.split("@")
            pred = (rb if name == "rb" else rs) > float(t)
            counts[key] += [(pred & truth).sum(), (pred & ~truth).sum(), (~pred & truth).sum()]
    out = {key: float(2 * tp / max(2 * tp + fp + fn, 1)) for key, (tp, fp, fn) in counts.items()}
    truth_all = np.concatenate(ranked["truth"])
    for name in ("rb", "rs"):
        out[f"{name} AP"] = average_precision(np.concatenate(ranked[name]), truth_all)
    return out


def average_precision(scores: np.ndarray, truth: np.ndarray) -> float:
    """Area under the precision-recall curve over all pairs (threshold-free: shows learning before
    any probability crosses tau); a constant predictor scores the positive rate."""
    order = np.argsort(-scores, kind="stable")
    hits = truth[order].astype(np.float64)
    if not hits.sum():
        return 0.0
    precision = np.cumsum(hits) / np.arange(1, len(hits) + 1)
    return float((precision * hits).sum() / hits.sum())


def f1_text(f1: dict[str, float]) -> str:
    return ", ".join(f"{k.replace('rs', 'SR-Prior').replace('rb', 'R^b')} {v:.3f}" for k, v in f1.items())


def run_schedule(config: NetConfig, loops: list[list[Trajectory]], files: NeighbourhoodFiles, args, quiet=False):
    bundle = ModelBundle.random_init(config, seed=args.seed)
    seen: list[Trajectory] = []
    figures = []
    for k, new in enumerate(loops, start=1):
        seen += new
        fig = train_loop(bundle, seen, files, args, k)
        figures.append(fig)
        if not quiet:
            print(
                f"loop {k}: {fig.interactions:5d} interactions, {fig.scenes:3d} scenes, {fig.clouds:4d} clouds | "
                f"data {fig.data_s:5.1f} s  BR {fig.br_s:6.1f} s ({fig.br_objects / fig.br_s:5.0f} objects/s)  "
                f"SR {fig.sr_s:5.1f} s | loop {fig.total_s:6.1f} s",
                flush=True,
            )
    return bundle, figures


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--room", default="bathroom")
    ap.add_argument("--loops", type=int, default=5)
    ap.add_argument("--interactions", type=int, default=1000)
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--preset", default="cpu", choices=["cpu", "cpu_wide", "paper", "tiny"])
    ap.add_argument("--baseline", default="paper", choices=["cpu", "cpu_wide", "paper", "none"])
    ap.add_argument("--precision", default="float32", choices=["float32", "bfloat16"])
    ap.add_argument("--scenes-per-step", type=int, default=1)
    ap.add_argument("--slice-scenes", type=int, default=3, help="BR steps timed for the baseline's estimate")
    ap.add_argument("--test-scenes", type=int, default=30)
    ap.add_argument("--compare-wide", type=int, default=0, metavar="LOOPS")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    as_training_worker()
    torch.set_num_threads(args.threads)
    config = NetConfig.cpu_wide() if args.preset == "cpu_wide" else NetConfig.preset(args.preset)
    store = BenchmarkStore(args.data_dir)
    print(
        f"benchmark {BENCHMARK_VERSION} at {args.data_dir}, {args.room}: {args.loops} loops x {args.interactions} "
        f"interactions, {args.epochs} epochs BR then SR per loop on all replay so far; preset {args.preset}, "
        f"precision {args.precision}, {args.scenes_per_step} scene(s) per BR step, "
        f"{args.threads} threads, "
        f"load average {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    loops = replay_loops(store, args.room, args.loops, args.interactions, args.seed)
    tests = [store.load(s.scene_id) for s in store.list_scenes(room_type=args.room, split="test")[: args.test_scenes]]
    with tempfile.TemporaryDirectory(prefix="ifr-bench-nbhd-") as cache:
        files = NeighbourhoodFiles(Path(cache))
        bundle, figures = run_schedule(config, loops, files, args)
        total = sum(f.total_s for f in figures)
        print(f"total training time: {total:.1f} s ({total / 60:.1f} min), load average {os.getloadavg()[0]:.2f}")
        f1 = heldout_f1(bundle, tests)
        f1_half = heldout_f1(halved(bundle), tests)
        print(f"held-out F1 on {len(tests)} {args.room} test scenes: {f1_text(f1)}")
        print(f"the same with float16-rounded weights: {f1_text(f1_half)}")
        if args.baseline != "none":
            print_baseline(args, loops, figures, total)
        if args.compare_wide:
            # the schedule just run is the narrow side when it covers the same loops (same seed, same data)
            same = args.preset == "cpu" and args.compare_wide == args.loops
            narrow = (f1, total) if same else None
            compare_wide(args, loops[: args.compare_wide], files, tests, narrow)


def print_baseline(args, loops, figures: list[LoopFigures], total: float) -> None:
    base = NetConfig.cpu_wide() if args.baseline == "cpu_wide" else NetConfig.preset(args.baseline)
    per_object, per_cloud = baseline_rates(base, loops[0], args)
    estimate = sum(f.br_objects * per_object + f.clouds * per_cloud for f in figures)
    print(
        f"baseline {args.baseline}: {1 / per_object:.1f} BR objects/s, {1 / per_cloud:.1f} encodings/s (timed slice); "
        f"same schedule estimated {estimate:.0f} s ({estimate / 3600:.1f} h) vs {total:.0f} s measured: "
        f"{estimate / total:.0f}x"
    )


def compare_wide(args, loops, files: NeighbourhoodFiles, tests: list[Scene], narrow=None) -> None:
    results = {} if narrow is None else {"cpu": narrow}
    for name, config in (("cpu", NetConfig.cpu()), ("cpu_wide", NetConfig.cpu_wide())):
        if name in results:
            continue
        started = time.perf_counter()
        bundle, _ = run_schedule(config, loops, files, args, quiet=True)
        results[name] = (heldout_f1(bundle, tests), time.perf_counter() - started)
    (narrow, t_n), (wide, t_w) = results["cpu"], results["cpu_wide"]
    print(f"equal data ({len(loops)} loops): cpu in {t_n:.0f} s: {f1_text(narrow)}")
    print(f"equal data ({len(loops)} loops): cpu_wide in {t_w:.0f} s: {f1_text(wide)}")
    print("cpu_wide gain: " + ", ".join(f"{k} {wide[k] - narrow[k]:+.3f}" for k in narrow))


if __name__ == "__main__":
    main()
