"""What a learner gets from memorising clouds instead of learning geometry: a frozen random encoder.

    .venv/bin/python bench/bench_memorisation.py [--data-dir var/data] [--scenes 60] [--epochs 30]

Per room type: the `cpu` preset's encoder at a random init (seed 0; BatchNorm statistics taken from
the training objects so no feature is dead), frozen; a fresh BR pair head trained on every pair of
`--scenes` training scenes (weighted BCE as BR-Prior-Net, `--epochs`); F1 of R^b > 0.5 on those
training scenes and on as many test scenes, next to the category oracle's test F1 (what knowing
every object's category gives). On benchmark v1 test clouds were training clouds, so random features
named each instance and the head could recall its relations; on v2 every instance has its own cloud.
A large train-test gap with a low test F1 means the clouds can be told apart but not generalised
from. Figures, not assertions.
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

from services.common.scoring import score_graph  # noqa: E402
from services.env.benchmark.oracles import oracle_f1  # noqa: E402
from services.env.benchmark.scene import Scene  # noqa: E402
from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.model.training import weighted_bce  # noqa: E402
from services.nets.br_prior import BRPriorNet, PairHead  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402

ROOMS = ("kitchen", "bathroom", "bedroom", "living_room")


def frozen_features(encoder: BRPriorNet, scenes: list[Scene], calibrate: list[Scene]) -> list[torch.Tensor]:
    """Features of each scene's objects from the frozen encoder, its BN statistics from `calibrate`."""
    for module in encoder.modules():
        if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
            module.reset_running_stats()
            module.momentum = None  # a cumulative average over every calibration batch
    encoder.train()
    with torch.no_grad():
        for scene in calibrate:
            encoder.encode(torch.from_numpy(scene.points).float())
    encoder.eval()
    with torch.no_grad():
        return [encoder.encode(torch.from_numpy(s.points).float()) for s in scenes]


def relation_tuples(scene: Scene) -> list[tuple[int, int, str]]:
    return [(r.trigger, r.responder, r.type) for r in scene.relations]


def mean_f1(head: PairHead, feats: list[torch.Tensor], scenes: list[Scene]) -> float:
    head.eval()
    with torch.no_grad():
        return float(
            np.mean(
                [
                    score_graph((torch.sigmoid(head.all_pairs(f)) > 0.5).numpy(), s.adjacency() > 0.5).f1
                    for f, s in zip(feats, scenes, strict=True)
                ]
            )
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    store = BenchmarkStore(args.data_dir)
    config = NetConfig.cpu()
    print(
        f"benchmark {args.data_dir}, {args.scenes} train and test scenes per room, {args.epochs} epochs, "
        f"load {os.getloadavg()[0]:.2f}"
    )
    print(f"{'room':<12}{'train F1':>10}{'test F1':>10}{'cat-oracle test F1':>20}{'seconds':>9}")
    for room in ROOMS:
        started = time.perf_counter()
        train = [store.load(s.scene_id) for s in store.list_scenes(room_type=room, split="train")[: args.scenes]]
        test = [store.load(s.scene_id) for s in store.list_scenes(room_type=room, split="test")[: args.scenes]]
        torch.manual_seed(0)
        encoder = BRPriorNet(config)
        train_feats = frozen_features(encoder, train, calibrate=train)
        test_feats = frozen_features(encoder, test, calibrate=train)
        head = PairHead(config.feat_dim, config.pair_hidden, config.head_activation)
        opt = torch.optim.Adam(head.parameters(), lr=1e-3)
        rng = np.random.default_rng(0)
        for _ in range(args.epochs):
            head.train()
            for k in rng.permutation(len(train)):
                truth = torch.from_numpy(train[k].adjacency()).float()
                loss = weighted_bce(head.all_pairs(train_feats[k]), truth, config.pos_weight)
                opt.zero_grad()
                loss.backward()
                opt.step()
        oracle = np.mean([oracle_f1([o.category for o in s.objects], relation_tuples(s))[0] for s in test])
        print(
            f"{room:<12}{mean_f1(head, train_feats, train):>10.3f}{mean_f1(head, test_feats, test):>10.3f}"
            f"{oracle:>20.3f}{time.perf_counter() - started:>9.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
