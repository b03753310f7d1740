"""BR training steps in shares (single-threaded workers, BatchNorm synchronised across them) against one batch on
torch's intra-op threads, side by side, on real benchmark scenes.

    .venv/bin/python bench/bench_shares.py [--data-dir var/data] [--room-type bathroom] [--scenes 12]
        [--preset cpu] [--rounds 2] [--allocator tuned|default]

One step per scene, every row of the scene observed (the ground-truth rows), Adam, float32: what a
training job does per scene. Each round times, over the same scenes: one batch with 2 intra-op
threads (what `shares: 1` runs in a 2-thread worker), one batch with 1 thread, and 2 shares; rounds
alternate so a change of load shows. Prints objects/s of each and the ratio of 2 shares to one
batch on 2 threads. Figures, not assertions.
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

from bench.worker_openmp import as_training_worker  # noqa: E402
from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.model.bundle import ModelBundle  # noqa: E402
from services.model.datasets import TrainingData, Trajectory  # noqa: E402
from services.model.training import train_br  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402
from services.nets.fast import tune_allocator  # noqa: E402


def trajectories(store: BenchmarkStore, room: str, scenes: int) -> list[Trajectory]:
    out = []
    for meta in store.list_scenes(split="train", room_type=room)[:scenes]:
        scene = store.load(meta.scene_id)
        truth = scene.adjacency()
        out.append(
            Trajectory(
                scene_key=meta.scene_id,
                points=np.asarray(scene.points, dtype=np.float32),
                centres=np.asarray(scene.centres, dtype=np.float32),
                scales=np.asarray(scene.scales, dtype=np.float32),
                steps=[(i, truth[i]) for i in range(truth.shape[0])],
            )
        )
    return out


def objects_per_second(data: TrainingData, config: NetConfig, threads: int, shares: int) -> float:
    torch.set_num_threads(threads)
    bundle = ModelBundle.random_init(config, seed=0)
    objects = sum(s.n for s in data.scenes)
    started = time.perf_counter()
    train_br(bundle, data, epochs=1, seed=0, shares=shares)
    return objects / (time.perf_counter() - started)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--room-type", default="bathroom")
    ap.add_argument("--scenes", type=int, default=12)
    ap.add_argument("--preset", default="cpu", choices=["cpu", "paper", "tiny"])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument(
        "--allocator",
        choices=["tuned", "default"],
        default="tuned",
        help="tuned: glibc malloc as the training worker sets it (services/nets/fast.py tune_allocator); "
        "default: glibc's own",
    )
    args = ap.parse_args()
    as_training_worker()
    if args.allocator == "tuned":
        tune_allocator()
    config = NetConfig.preset(args.preset)
    data = TrainingData.build(trajectories(BenchmarkStore(args.data_dir), args.room_type, args.scenes), config)
    objects = sum(s.n for s in data.scenes)
    print(
        f"{len(data.scenes)} {args.room_type} training scenes ({objects} objects; held-out scenes are "
        f"encoded once per epoch too), preset {args.preset}, {args.allocator} allocator, load "
        f"{os.getloadavg()[0]:.2f}",
        flush=True,
    )
    runs = {"one batch, 2 threads": (2, 1), "one batch, 1 thread": (1, 1), "2 shares": (2, 2)}
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(args.rounds):
        for name, (threads, shares) in runs.items():
            rates[name].append(objects_per_second(data, config, threads, shares))
            print(f"  {name}: {rates[name][-1]:.1f} objects/s (load {os.getloadavg()[0]:.2f})", flush=True)
    for name, values in rates.items():
        print(f"{name:>22}: " + " / ".join(f"{v:.1f}" for v in values) + " objects/s")
    ratio = max(rates["2 shares"]) / max(rates["one batch, 2 threads"])
    print(f"2 shares / one batch on 2 threads: x{ratio:.2f} (best of {args.rounds} rounds each)")


if __name__ == "__main__":
    main()
