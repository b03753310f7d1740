"""BR training steps with glibc malloc's defaults and with `tune_allocator` (what the training worker
sets), side by side.

    .venv/bin/python bench/bench_allocator.py [--preset cpu] [--objects 48] [--steps 4] [--threads 1]

mallopt is process-wide and cannot be undone cleanly, so each setting runs in its own child process;
the two alternate twice so a change of load shows. A step is what a training job does per scene:
encode, all pairs, backward, Adam. Prints objects/s and minor page faults per step of each, and the
ratio. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def child(setting: str, preset: str, objects: int, steps: int, threads: int) -> dict[str, float]:
    import torch

    from services.nets.br_prior import BRPriorNet
    from services.nets.config import NetConfig
    from services.nets.fast import tune_allocator
    from services.nets.pointnet2 import build_neighbourhoods

    if setting == "tuned":
        tune_allocator()
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    config = NetConfig.preset(preset)
    net = BRPriorNet(config).train()
    optimiser = torch.optim.Adam(net.parameters(), 1e-3)
    xyz = torch.rand(objects, config.n_points, 3) - 0.5
    nbhd = build_neighbourhoods(xyz, config)

    def step() -> None:
        optimiser.zero_grad()
        net.pairs(net.encode(xyz, nbhd)).square().mean().backward()
        optimiser.step()

    step()  # warm-up: first-touch allocations are not what a long job pays
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    started = time.perf_counter()
    for _ in range(steps):
        step()
    elapsed = time.perf_counter() - started
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
    return {"objects_per_s": steps * objects / elapsed, "faults_per_step": faults / steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu", choices=["cpu", "paper", "tiny"])
    ap.add_argument("--objects", type=int, default=48)
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--child", choices=["default", "tuned"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.preset, args.objects, args.steps, args.threads)))
        return
    print(f"preset {args.preset}, {args.objects} objects, {args.threads} threads, load {os.getloadavg()[0]:.2f}")
    results: dict[str, list[dict[str, float]]] = {"default": [], "tuned": []}
    for _ in range(2):
        for setting in results:
            command = [sys.executable, __file__, "--child", setting, *sys.argv[1:]]
            out = subprocess.run(command, capture_output=True, text=True, check=True).stdout
            results[setting].append(json.loads(out.strip().splitlines()[-1]))
    for setting, runs in results.items():
        rates = " / ".join(f"{r['objects_per_s']:.1f}" for r in runs)
        faults = " / ".join(f"{r['faults_per_step']:.0f}" for r in runs)
        print(f"{setting:>8}: {rates} objects/s, {faults} page faults per step")
    best = {s: max(r["objects_per_s"] for r in runs) for s, runs in results.items()}
    print(f"tuned / default (best of each): x{best['tuned'] / best['default']:.2f}; load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
