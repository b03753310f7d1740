"""BR training throughput of a preset in float32 and under bfloat16 CPU autocast, side by side.

    .venv/bin/python bench/bench_precision.py [--preset cpu] [--objects 48] [--repeats 3] [--threads 2]

Forward + backward of the encoder on random zero-centred clouds (neighbourhoods built once, as
training caches them), alternating the two precisions twice so a change of load shows. Prints
objects/s of each and their ratio, and whether this CPU has native bfloat16 (what `precision: auto`
decides on). Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.worker_openmp import as_training_worker  # noqa: E402
from services.model.training import resolve_precision  # noqa: E402
from services.nets.br_prior import BRPriorNet  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402
from services.nets.fast import bf16_supported  # noqa: E402
from services.nets.pointnet2 import build_neighbourhoods  # noqa: E402


def objects_per_second(net: BRPriorNet, xyz: torch.Tensor, nbhd, precision: str, repeats: int) -> float:  # noqa: ANN001
    started = time.perf_counter()
    for _ in range(repeats):
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16"):
            feats = net.encode(xyz, nbhd)
        feats.float().sum().backward()
    return repeats * xyz.shape[0] / (time.perf_counter() - started)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu", choices=["cpu", "paper", "tiny"])
    ap.add_argument("--objects", type=int, default=48)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    as_training_worker()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    config = NetConfig.preset(args.preset)
    net = BRPriorNet(config).train()
    xyz = torch.rand(args.objects, config.n_points, 3) - 0.5
    nbhd = build_neighbourhoods(xyz, config)
    print(f"preset {args.preset}, {args.objects} objects, {args.threads} threads, load {os.getloadavg()[0]:.2f}")
    print(f"native bfloat16: {bf16_supported()} -> precision auto = {resolve_precision('auto')}")
    rates: dict[str, list[float]] = {"float32": [], "bfloat16": []}
    for _ in range(2):
        for precision in rates:
            rates[precision].append(objects_per_second(net, xyz, nbhd, precision, args.repeats))
    for precision, values in rates.items():
        print(f"{precision:>9}: " + " / ".join(f"{v:.1f}" for v in values) + " objects/s")
    ratio = max(rates["bfloat16"]) / max(rates["float32"])
    print(f"bfloat16 / float32 (best of each): x{ratio:.2f}")


if __name__ == "__main__":
    main()
