"""Sampling and grouping of new clouds (what a cold scene prior pays before any network runs), on
real benchmark scenes: farthest point sampling and ball query of every level, the C kernel
(services/nets/_sampling.c) against the torch formulation it replaced (services/nets/reference_sampling.py, its ball
query searching a prefix first), side by side in one run.

    .venv/bin/python bench/bench_sampling.py [--data-dir var/data] [--split test] [--scenes 12]
        [--presets cpu,paper]

One thread (a serving shard's share). Counts the objects whose centres or neighbours differ
between the two at any level (`--split all --scenes 0`: every cloud of the benchmark) and prints
milliseconds per scene of each step and the ratios. Figures, not assertions.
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

from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.nets import reference_sampling as torch_ops  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402
from services.nets.pointnet2 import ball_query, farthest_point_sample, index_points  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--split", default="test", choices=["train", "test", "ood", "all"])
    ap.add_argument("--scenes", type=int, default=12, help="0: every scene of the split")
    ap.add_argument("--presets", default="cpu,paper")
    args = ap.parse_args()
    torch.set_num_threads(1)
    store = BenchmarkStore(args.data_dir)
    ids = [s.scene_id for s in store.list_scenes(split=None if args.split == "all" else args.split)]
    ids = ids[: args.scenes or None]
    clouds = [torch.from_numpy(np.asarray(store.load(i).points, dtype=np.float32)) for i in ids]
    objects = sum(c.shape[0] for c in clouds)
    print(
        f"{len(clouds)} scenes ({args.split}), {objects} objects ({objects / len(clouds):.0f} per scene), 1 thread, "
        f"load {os.getloadavg()[0]:.2f}"
    )
    for preset in args.presets.split(","):
        config = NetConfig.preset(preset)
        spent = {"fps, kernel": 0.0, "fps, torch": 0.0, "ball, kernel": 0.0, "ball, torch": 0.0}
        differing = 0  # objects whose centres or neighbours differ at some level
        for xyz in clouds:
            level, differs = xyz, torch.zeros(len(xyz), dtype=torch.bool)
            for npoint, radius in zip(config.sa_npoints, config.sa_radii, strict=True):
                started = time.perf_counter()
                idx = farthest_point_sample(level, npoint)
                spent["fps, kernel"] += time.perf_counter() - started
                started = time.perf_counter()
                differs |= (idx != torch_ops.farthest_point_sample(level, npoint)).any(1)
                spent["fps, torch"] += time.perf_counter() - started
                centres = index_points(level, idx)
                started = time.perf_counter()
                groups = ball_query(radius, config.sa_nsample, level, centres)
                spent["ball, kernel"] += time.perf_counter() - started
                started = time.perf_counter()
                differs |= (groups != torch_ops.ball_query(radius, config.sa_nsample, level, centres)).flatten(1).any(1)
                spent["ball, torch"] += time.perf_counter() - started
                level = centres
            differing += int(differs.sum())
        per_scene = {k: v / len(clouds) * 1e3 for k, v in spent.items()}
        print(f"{preset}: " + ", ".join(f"{k} {v:.1f} ms" for k, v in per_scene.items()) + " per scene")
        kernel = per_scene["fps, kernel"] + per_scene["ball, kernel"]
        baseline = per_scene["fps, torch"] + per_scene["ball, torch"]
        fps_ratio = per_scene["fps, torch"] / per_scene["fps, kernel"]
        ball_ratio = per_scene["ball, torch"] / per_scene["ball, kernel"]
        rate = objects / len(clouds) / kernel * 1e3
        print(
            f"{preset}: objects whose centres or neighbours differ: {differing} of {objects}; "
            f"fps x{fps_ratio:.2f}, ball x{ball_ratio:.2f}; sampling + grouping {kernel:.1f} ms per scene "
            f"against {baseline:.1f} (x{baseline / kernel:.2f}; {rate:.0f} objects/s)"
        )
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
