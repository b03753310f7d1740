"""Held-out accuracy of BR training settings (shares, precision) side by side, at equal data and start.

    .venv/bin/python bench/bench_shares_accuracy.py [--data-dir var/data] [--room bathroom]
        [--interactions 5000] [--epochs 8] [--seeds 0,1] [--shares 1,2] [--precisions float32]
        [--test-scenes 30] [--data-seed 0]

One training job's work (BR then SR, `--epochs` each, on `--interactions` of random-exploration
replay with ground-truth rows, as bench/bench_train.py builds it) starting from the shipped model,
once per seed and setting (every `shares` with every BR `precision`); the replay and the start are
the same for all, so the seed (the order of the steps) and the setting are all that differ. Prints,
per run, its time and the held-out F1 (at tau and at 0.5) and average precision of R^b and the
SR-Prior on test scenes of the room, then each setting's mean difference from the first and the
spread between seeds of the same setting. From the shipped model, not from scratch: from scratch a
short run takes off or does not, which says nothing about a setting. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_train import f1_text, heldout_f1, replay_loops  # noqa: E402
from bench.worker_openmp import as_training_worker  # noqa: E402
from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.model import shipped  # noqa: E402
from services.model.datasets import TrainingData  # noqa: E402
from services.model.training import train_br, train_sr  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--room", default="bathroom")
    ap.add_argument("--interactions", type=int, default=5000)
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--shares", default="1,2", help="shares to run (a run is deterministic: rerun one alone)")
    ap.add_argument("--precisions", default="float32", help="BR precisions to run (float32, bfloat16)")
    ap.add_argument("--test-scenes", type=int, default=30)
    ap.add_argument("--data-seed", type=int, default=0)
    args = ap.parse_args()
    as_training_worker()
    torch.set_num_threads(2)
    store = BenchmarkStore(args.data_dir)
    (replay,) = replay_loops(store, args.room, 1, args.interactions, args.data_seed)
    tests = [store.load(s.scene_id) for s in store.list_scenes(room_type=args.room, split="test")[: args.test_scenes]]
    start, _ = shipped.load(shipped.SHIPPED_DIR / "default")
    data = TrainingData.build(replay, start.config)
    print(
        f"{args.room}: {args.interactions} interactions over {len(data.scenes)} scenes ({data.pool.size} clouds), "
        f"{args.epochs} epochs BR then SR from the shipped model, {len(tests)} test scenes; load "
        f"{os.getloadavg()[0]:.2f}",
        flush=True,
    )
    print(f"shipped model before training: {f1_text(heldout_f1(start, tests))}", flush=True)
    settings = [(int(n), p) for p in args.precisions.split(",") for n in args.shares.split(",")]
    results: dict[tuple[int, str], list[dict[str, float]]] = {s: [] for s in settings}
    for seed in (int(s) for s in args.seeds.split(",")):
        for shares, precision in settings:
            bundle, _ = shipped.load(shipped.SHIPPED_DIR / "default")
            started = time.perf_counter()
            train_br(bundle, data, epochs=args.epochs, seed=seed, shares=shares, precision=precision)
            train_sr(bundle, data, epochs=args.epochs, seed=seed, shares=shares)
            spent = time.perf_counter() - started
            f1 = heldout_f1(bundle, tests)
            results[(shares, precision)].append(f1)
            print(
                f"seed {seed}, {shares} share(s), {precision}: {spent:.0f} s (load {os.getloadavg()[0]:.2f}); "
                f"{f1_text(f1)}",
                flush=True,
            )
    first, *others = settings
    for key in results[first][0]:
        base = np.array([r[key] for r in results[first]])
        line = f"{key}: {first[0]} share(s) {first[1]} {base.mean():.3f} (seeds {', '.join(f'{v:.3f}' for v in base)})"
        for other in others:
            vals = np.array([r[key] for r in results[other]])
            line += (
                f"; {other[0]} share(s) {other[1]} {vals.mean():.3f} (seeds {', '.join(f'{v:.3f}' for v in vals)}): "
                f"difference {vals.mean() - base.mean():+.3f}"
            )
        print(line)


if __name__ == "__main__":
    main()
