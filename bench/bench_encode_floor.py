"""Where a cold scene prior's time goes, per serving shard, and the arithmetic floor of the encoder
on this CPU: what the serving targets (50 ms `cpu`, 500 ms `paper`, 70 new objects, 2 cores;
docs/speed.md, Where the targets stand) can and cannot reach here.

    .venv/bin/python bench/bench_encode_floor.py [--data-dir var/data] [--objects 35] [--presets cpu,paper]
        [--precisions float32,bfloat16] [--repeats 3] [--version-dir DIR]

One thread (one of the two shards a 70-object request is split into). For each preset: farthest
point sampling and ball query of every level, then the fast encoder (services/nets/fast.py) on the same
objects in each precision (default float32, and bfloat16 where this CPU has it natively, which is
what the service then runs); the multiply-adds the encoder's layers need per object (counted from
the config: every group member through the level's MLP, the head); the rate that implies; and what
70 objects would take on 2 cores at that rate, and for float32 at this CPU's AVX2 peak (2 FMA
units x 8 lanes x the clock, read from /proc/cpuinfo). Weights are a random init unless
--version-dir names a bundle (the arithmetic does not depend on them). Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.model.bundle import ModelBundle, load_bundle  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402
from services.nets.fast import FastEncoder, bf16_supported  # noqa: E402
from services.nets.pointnet2 import ball_query, build_neighbourhoods, farthest_point_sample, index_points  # noqa: E402


def multiply_adds(config: NetConfig) -> int:
    """Per object, as the fast path computes them: each level's group members through its MLP
    (the first layer on [p - c, f]), then the head."""
    total, channels = 0, 3
    for npoint, widths in zip(config.sa_npoints, config.sa_mlps, strict=True):
        rows = npoint * config.sa_nsample
        sizes = (3 + channels, *widths)
        total += rows * sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))
        channels = widths[-1]
    return total + channels * config.feat_dim


def clock_ghz() -> float:
    mhz = [float(line.split(":")[1]) for line in Path("/proc/cpuinfo").read_text().splitlines() if "MHz" in line]
    return max(mhz) / 1000 if mhz else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--objects", type=int, default=35, help="one shard of a 70-object scene")
    ap.add_argument("--presets", default="cpu,paper")
    ap.add_argument("--precisions", default="float32,bfloat16" if bf16_supported() else "float32")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--version-dir", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    store = BenchmarkStore(args.data_dir)
    clouds, ids = [], iter(store.list_scenes(split="test"))
    while sum(c.shape[0] for c in clouds) < args.objects:
        clouds.append(torch.from_numpy(np.asarray(store.load(next(ids).scene_id).points, dtype=np.float32)))
    xyz = torch.cat(clouds)[: args.objects].contiguous()
    ghz = clock_ghz()
    peak = 2 * 2 * 8 * ghz  # GFLOPS of one core: 2 FMA units, 8 float32 lanes, 2 flops per FMA
    print(
        f"{args.objects} test objects, 1 thread, load {os.getloadavg()[0]:.2f}; clock {ghz:.2f} GHz, "
        f"float32 peak {peak:.0f} GFLOPS per core (AVX2 FMA)"
    )
    for preset in args.presets.split(","):
        config = NetConfig.preset(preset)
        bundle = load_bundle(args.version_dir) if args.version_dir else ModelBundle.random_init(config)
        if bundle.config != config:
            bundle = ModelBundle.random_init(config)
        dtypes = {name: getattr(torch, name) for name in args.precisions.split(",")}
        encoders = {name: FastEncoder(bundle.br.encoder, dtype=dtype) for name, dtype in dtypes.items()}
        spent: dict[str, list[float]] = {"fps": [], "ball query": [], **{name: [] for name in encoders}}
        for _ in range(args.repeats):
            level, fps, ball = xyz, 0.0, 0.0
            for npoint, radius in zip(config.sa_npoints, config.sa_radii, strict=True):
                started = time.perf_counter()
                centres = index_points(level, farthest_point_sample(level, npoint))
                fps += time.perf_counter() - started
                started = time.perf_counter()
                ball_query(radius, config.sa_nsample, level, centres)
                ball += time.perf_counter() - started
                level = centres
            spent["fps"].append(fps)
            spent["ball query"].append(ball)
            nbhd = build_neighbourhoods(xyz, config)
            for name, encoder in encoders.items():  # alternating, so the machine's moods hit each alike
                started = time.perf_counter()
                encoder(xyz, nbhd)
                spent[name].append(time.perf_counter() - started)
        best = {k: min(v) for k, v in spent.items()}
        macs = multiply_adds(config)
        print(
            f"{preset}: per shard of {args.objects}: FPS {best['fps'] * 1e3:.1f} ms, ball query "
            f"{best['ball query'] * 1e3:.1f} ms (best of {args.repeats}); {macs / 1e6:.1f} M multiply-adds per object"
        )
        for name in encoders:
            rate = 2 * macs * args.objects / best[name] / 1e9
            at_rate_ms = 2 * macs * 70 / (2 * rate * 1e9) * 1e3
            line = (
                f"{preset}: {name} encoder {best[name] * 1e3:.1f} ms (best of {args.repeats}, median "
                f"{statistics.median(spent[name]) * 1e3:.1f}) -> {rate:.1f} GFLOPS; 70 objects on 2 cores "
                f"{at_rate_ms:.0f} ms at this rate"
            )
            if name == "float32":
                line += (
                    f" ({rate / peak:.0%} of the AVX2 peak, at which {2 * macs * 70 / (2 * peak * 1e9) * 1e3:.0f} ms)"
                )
            print(line)


if __name__ == "__main__":
    main()
