"""How fast BR-Prior-Net fits its own training rows: every object's row of `--scenes` bathroom
training scenes observed, trained epoch by epoch, the training positives' R^b printed after each.

    .venv/bin/python bench/probe_fit.py [--lr 1e-3] [--scenes 40] [--epochs 12] [--preset cpu]

Shows whether a schedule's epochs are enough for the network to become sure of pairs it has seen
(the share of training positives above 0.9, and of negatives). Figures, not assertions.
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

from bench.bench_train import episode  # noqa: E402
from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.model.bundle import ModelBundle  # noqa: E402
from services.model.datasets import TrainingData  # noqa: E402
from services.model.training import pool_features, train_br  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--preset", default="cpu", choices=["cpu", "paper", "tiny"])
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    store = BenchmarkStore(args.data_dir)
    rng = np.random.default_rng(0)
    ids = [s.scene_id for s in store.list_scenes(room_type="bathroom", split="train")][: args.scenes]
    trajectories = [episode(store.load(i), rng, "all-rows", 10_000, 10_000) for i in ids]
    config = NetConfig.preset(args.preset)
    bundle = ModelBundle.random_init(config, seed=0)
    data = TrainingData.build(trajectories, config)
    print(
        f"{args.scenes} bathroom scenes, every row, preset {args.preset}, lr {args.lr}, load {os.getloadavg()[0]:.2f}"
    )
    started = time.perf_counter()
    for epoch in range(1, args.epochs + 1):
        train_br(bundle, data, epochs=1, seed=epoch, lr=args.lr)
        feats = pool_features(bundle, data.pool)
        pos, neg = [], []
        with torch.no_grad():
            for s in data.scenes:
                p = torch.sigmoid(bundle.br.pairs(feats[s.clouds]))[s.rows]
                pos.append(p[s.obs > 0.5])
                neg.append(p[s.obs < 0.5])
        p, n = torch.cat(pos), torch.cat(neg)
        print(
            f"epoch {epoch:>2} {time.perf_counter() - started:>6.0f} s: training positives median {p.median():.3f}, "
            f"q90 {p.quantile(0.9):.3f}, share > 0.9 {(p > 0.9).float().mean():.3f}; negatives q99 "
            f"{n.quantile(0.99):.3f}, share > 0.9 {(n > 0.9).float().mean():.4f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
