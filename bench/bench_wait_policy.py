"""One training job's epochs with the worker's OpenMP threads sleeping between ops, spinning a
bounded while (what the training worker does), and spinning by libgomp's default, side by side.

    .venv/bin/python bench/bench_wait_policy.py [--data-dir var/data] [--room bathroom]
        [--interactions 5000] [--epochs 2] [--threads 2] [--policies passive,spin,default]

Each policy runs in its own process (OpenMP reads its environment once, at load): the data of
`--interactions` random-exploration interactions is built as a job builds it, then `--epochs` BR
epochs and `--epochs` SR epochs from the shipped model, `precision: auto`, timed per epoch; the
environments are services.model.jobs.runner.worker_environment's. Prints seconds per epoch and
each policy's ratio to the first. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

POLICIES = ("passive", "spin", "default")


def environment(policy: str) -> dict[str, str]:
    """The child's environment: the worker's own for "spin"; PASSIVE; or neither variable set
    ("default": libgomp's own short spin)."""
    from services.model.jobs.runner import worker_environment  # noqa: PLC0415

    if policy == "spin":
        return worker_environment(spin_wait=True)
    env = {k: v for k, v in os.environ.items() if k not in {"OMP_WAIT_POLICY", "GOMP_SPINCOUNT"}}
    return {**env, "OMP_WAIT_POLICY": "PASSIVE"} if policy == "passive" else env


def child(args: argparse.Namespace) -> None:
    import time

    import torch

    from bench.bench_train import replay_loops
    from services.env.benchmark.store import BenchmarkStore
    from services.model import shipped
    from services.model.datasets import TrainingData
    from services.model.training import train_br, train_sr
    from services.nets.fast import tune_allocator

    tune_allocator()  # as the worker does
    torch.set_num_threads(args.threads)
    (replay,) = replay_loops(BenchmarkStore(args.data_dir), args.room, 1, args.interactions, 0)
    bundle, _ = shipped.load(shipped.SHIPPED_DIR / "default")
    data = TrainingData.build(replay, bundle.config)
    times: dict[str, list[float]] = {"br": [], "sr": []}
    last = [time.perf_counter()]

    def tick(report) -> None:  # noqa: ANN001
        now = time.perf_counter()
        times[report.stage].append(now - last[0])
        last[0] = now

    train_br(bundle, data, epochs=args.epochs, seed=0, precision="auto", on_epoch=tick)
    last[0] = time.perf_counter()
    train_sr(bundle, data, epochs=args.epochs, seed=0, on_epoch=tick)
    print(json.dumps({"scenes": len(data.scenes), "clouds": data.pool.size, **times}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--room", default="bathroom")
    ap.add_argument("--interactions", type=int, default=5000)
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args)
        return
    policies = args.policies.split(",")
    if unknown := set(policies) - set(POLICIES):
        ap.error(f"unknown policies {sorted(unknown)}; choose from {POLICIES}")
    print(
        f"{args.room}: {args.interactions} interactions, {args.epochs} epochs BR then SR, {args.threads} threads, "
        f"load {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    first: float | None = None
    for policy in policies:
        argv = [sys.executable, __file__, "--child", *sys.argv[1:]]
        out = subprocess.run(argv, env=environment(policy), capture_output=True, text=True, check=True, cwd=ROOT)
        fig = json.loads(out.stdout.strip().splitlines()[-1])
        br = sum(fig["br"]) / len(fig["br"])
        first = first or br
        print(
            f"{policy:>8s}: BR {', '.join(f'{t:.1f}' for t in fig['br'])} s per epoch, SR "
            f"{', '.join(f'{t:.1f}' for t in fig['sr'])} s (the first includes the features) | BR x{first / br:.2f} "
            f"of {policies[0]} | {fig['scenes']} scenes, {fig['clouds']} clouds; load {os.getloadavg()[0]:.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
