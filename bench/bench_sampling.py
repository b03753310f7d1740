"""Sampling and grouping of new clouds (what a cold scene prior pays before any network runs), on
real benchmark scenes: farthest point sampling and ball query per level, with the ball query's
prefix search against searching every ball whole, side by side.

    .venv/bin/python bench/bench_sampling.py [--data-dir var/data] [--scenes 12] [--presets cpu,paper]

One thread (a serving shard's share). Checks that both ball queries give the same neighbours and
prints milliseconds per scene of each step and the ratio. Figures, not assertions.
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
from services.model.nets.config import NetConfig  # noqa: E402
from services.model.nets.pointnet2 import ball_query, farthest_point_sample, index_points  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--scenes", type=int, default=12)
    ap.add_argument("--presets", default="cpu,paper")
    args = ap.parse_args()
    torch.set_num_threads(1)
    store = BenchmarkStore(args.data_dir)
    ids = [s.scene_id for s in store.list_scenes(split="test")][: args.scenes]
    clouds = [torch.from_numpy(np.asarray(store.load(i).points, dtype=np.float32)) for i in ids]
    objects = sum(c.shape[0] for c in clouds)
    print(
        f"{len(clouds)} test scenes, {objects} objects ({objects / len(clouds):.0f} per scene), 1 thread, "
        f"load {os.getloadavg()[0]:.2f}"
    )
    for preset in args.presets.split(","):
        config = NetConfig.preset(preset)
        spent = {"fps": 0.0, "ball, prefix first": 0.0, "ball, whole clouds": 0.0}
        identical = True
        for xyz in clouds:
            level = xyz
            for npoint, radius in zip(config.sa_npoints, config.sa_radii, strict=True):
                started = time.perf_counter()
                centres = index_points(level, farthest_point_sample(level, npoint))
                spent["fps"] += time.perf_counter() - started
                started = time.perf_counter()
                fast = ball_query(radius, config.sa_nsample, level, centres)
                spent["ball, prefix first"] += time.perf_counter() - started
                started = time.perf_counter()
                whole = ball_query(radius, config.sa_nsample, level, centres, prefix=False)
                spent["ball, whole clouds"] += time.perf_counter() - started
                identical &= torch.equal(fast, whole)
                level = centres
        per_scene = {k: v / len(clouds) * 1e3 for k, v in spent.items()}
        print(f"{preset}: " + ", ".join(f"{k} {v:.1f} ms" for k, v in per_scene.items()) + " per scene")
        ratio = per_scene["ball, whole clouds"] / per_scene["ball, prefix first"]
        total = per_scene["fps"] + per_scene["ball, prefix first"]
        print(
            f"{preset}: same neighbours {identical}; prefix-first ball query x{ratio:.2f}; "
            f"sampling + grouping {total:.1f} ms per scene ({objects / len(clouds) / total * 1e3:.0f} objects/s)"
        )
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
