"""BR training epochs in one process against Ray Train workers of a local cluster, side by side.

    .venv/bin/python bench/bench_parallel_training.py [--data-dir DIR] [--room bathroom]
        [--interactions 300] [--epochs 2] [--preset cpu] [--workers 2] [--cluster-nodes 2]

Builds one replay of random-exploration episodes on real benchmark training scenes (bench_train.py's
``replay_loops``), then trains BR from the same random init twice: ``train_br`` in this process (its
intra-op threads: all cores) and ``train_br_parallel`` on ``--workers`` Ray Train workers of a local
cluster of ``--cluster-nodes`` nodes started here (one CPU each). Prints seconds per epoch, objects/s
and the ratio, and each run's last epoch loss (the same steps: they should agree up to rounding).
Figures, not assertions; note the load average printed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_train import replay_loops  # noqa: E402
from services.common.ray_runtime import ADDRESS_ENV, loopback_environment  # noqa: E402
from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.model.bundle import ModelBundle  # noqa: E402
from services.model.datasets import TrainingData  # noqa: E402
from services.model.parallel import train_br_parallel  # noqa: E402
from services.model.training import train_br  # noqa: E402
from services.nets.config import NetConfig  # noqa: E402
from services.stack.ray_cluster import read_state  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data-dir", default=os.environ.get("IFR_DATA_DIR", "var/data"))
    parser.add_argument("--room", default="bathroom")
    parser.add_argument("--interactions", type=int, default=300)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cluster-nodes", type=int, default=2)
    args = parser.parse_args()
    config = NetConfig.preset(args.preset)
    store = BenchmarkStore(args.data_dir)
    replay = replay_loops(store, args.room, 1, args.interactions, seed=0)[0]
    data = TrainingData.build(replay, config)
    objects = sum(s.n for s in data.scenes)
    print(f"{len(replay)} episodes, {objects} objects per epoch, preset {args.preset}", flush=True)
    state_dir = Path(tempfile.mkdtemp(prefix="ifr-bench-ray-"))
    os.environ.update(loopback_environment())
    cluster = subprocess.Popen(
        [sys.executable, "-m", "services.stack.ray_cluster", "--nodes", str(args.cluster_nodes)]
        + ["--object-store-mb", "1024", "--state-dir", str(state_dir)],
        env=dict(os.environ),
    )
    try:
        while (state := read_state(state_dir)) is None:
            assert cluster.poll() is None, "the Ray cluster did not start"
            time.sleep(0.5)
        os.environ[ADDRESS_ENV] = state["address"]
        print(f"load average at start: {os.getloadavg()}", flush=True)
        results = {}
        runs = {
            "one process": lambda b: train_br(b, data, epochs=args.epochs, seed=0),
            f"{args.workers} Ray Train workers": lambda b: train_br_parallel(
                b, data, workers=args.workers, epochs=args.epochs, seed=0
            ),
        }
        for name, fit in runs.items():
            bundle = ModelBundle.random_init(config, seed=0)
            started = time.perf_counter()
            reports = fit(bundle)
            seconds = (time.perf_counter() - started) / args.epochs
            results[name] = seconds
            print(
                f"{name}: {seconds:.1f} s/epoch ({objects / seconds:.1f} objects/s), last loss {reports[-1].loss:.4f}"
            )
        base, wide = results.values()
        print(f"ratio (one process / workers): x{base / wide:.2f}; load average at end: {os.getloadavg()}")
        print("(the workers' time includes starting Ray Train's worker group once per call)")
    finally:
        cluster.terminate()
        cluster.wait(timeout=60)


if __name__ == "__main__":
    main()
