"""Explore-train runs on a private stack, timed per step, with PPO settings side by side.

    .venv/bin/python bench/bench_orchestrator.py [--room-type bathroom] [--loops 1] [--interactions 1000]
        [--settings gae,release] [--epochs 8] [--preset cpu] [--data-dir var/data]
        [--cluster-nodes 2 --rollout-workers 1,2 [--train-workers 2]]

Starts a private redis-server and the three services (``python -m services.X``, fresh model store: a
random-init version), then runs one explore-train run per PPO setting, every run starting from that
same version (``base_version``: the served random init, or ``--base-version`` of ``--model-store``)
with the same seed (``--no-train``: the policies alone, against that fixed model), and prints per
loop: interactions, exploration time (env + posteriors + policy, per interaction), training-job time,
policy-update time, mean reward and validation F1. Figures, not assertions; the load average is printed with them.

With ``--cluster-nodes N`` a local Ray cluster of N nodes is started first (services/stack/ray_cluster.py)
and the services join it; ``--rollout-workers 1,2`` runs each setting once per count, side by side, and
prints exploration's interactions/s with the ratio to the first count.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from services.common.auth import issue_token  # noqa: E402
from services.common.clients.model import ModelClient  # noqa: E402
from services.common.clients.orchestrator import OrchestratorClient  # noqa: E402
from services.common.ray_runtime import ADDRESS_ENV, loopback_environment  # noqa: E402
from services.common.schemas.runs import RunRequest, RunStatus  # noqa: E402
from services.stack.local import LocalStack  # noqa: E402
from services.stack.ray_cluster import read_state  # noqa: E402
from services.stack.redis_server import free_port  # noqa: E402


def wait(client: OrchestratorClient, run_id: str) -> RunStatus:
    shown = ""
    while True:
        status = client.run(run_id)
        line = f"  {run_id}: {status.status} loop {status.loop} {status.phase} {status.interactions_spent}"
        if line != shown:
            print(line, flush=True)
            shown = line
        if status.status in {"SUCCEEDED", "FAILED", "STOPPED"}:
            return status
        time.sleep(2.0)


def report(status: RunStatus) -> None:
    print(f"\n{status.run_id}: {status.status} {status.message or ''}; baseline F1 {status.baseline_f1 or 0:.3f}")
    print("loop  inter  scenes  explore_s  ms/inter  train_s  update_s  mean_reward  val_F1  val_MCC")
    for s in status.loops:
        per = 1000 * s.explore_s / max(1, s.interactions)
        print(
            f"{s.loop:>4} {s.interactions:>6} {s.scenes:>7} {s.explore_s:>10.1f} {per:>9.1f} {s.train_s:>8.1f} "
            f"{s.update_s:>9.2f} {s.mean_reward:>12.3f} {s.validation_f1 or 0:>7.3f} {s.validation_mcc or 0:>8.3f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--room-type", default="bathroom")
    parser.add_argument("--loops", type=int, default=1)
    parser.add_argument("--interactions", type=int, default=1000)
    parser.add_argument("--settings", default="gae,release")
    parser.add_argument("--epochs", type=int, default=8)
    parser.add_argument("--preset", default=None, help="IFR_MODEL_INIT_PRESET of the served random init")
    parser.add_argument("--max-train-scenes", type=int, default=None)
    parser.add_argument("--data-dir", default=os.environ.get("IFR_DATA_DIR", "var/data"))
    parser.add_argument("--train-workers", type=int, default=1, help="Ray Train workers a job")
    parser.add_argument("--rollout-workers", default="1", help="comma-separated: one run per count")
    parser.add_argument("--cluster-nodes", type=int, default=0, help="start a local Ray cluster of this many nodes")
    parser.add_argument("--no-train", action="store_true", help="explore + policy updates only, fixed model")
    parser.add_argument("--model-store", default=None, help="copy this model store in (default: a fresh one)")
    parser.add_argument("--base-version", default=None, help="the version every run starts from (default: served)")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="ifr-bench-orch-"))
    base = {**os.environ, "IFR_DATA_DIR": str(Path(args.data_dir).resolve()), "IFR_REDIS_PORT": str(free_port())}
    for var in ("IFR_ENV_PORT", "IFR_MODEL_PORT", "IFR_ORCH_PORT"):
        base[var] = str(free_port())
    base["IFR_ORCH_POLICY_STORE"] = str(root / "policies")
    if args.model_store:
        shutil.copytree(args.model_store, root / "models", ignore=shutil.ignore_patterns("cache"))
    if args.preset:
        base["IFR_MODEL_INIT_PRESET"] = args.preset
    cluster = None
    if args.cluster_nodes:
        cluster = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "services.stack.ray_cluster",
                "--nodes",
                str(args.cluster_nodes),
                "--state-dir",
                str(root / "ray"),
            ],
            env={**os.environ, **loopback_environment()},
        )
        while (state := read_state(root / "ray")) is None:
            assert cluster.poll() is None, "the Ray cluster did not start"
            time.sleep(0.5)
        base.update({ADDRESS_ENV: state["address"], **loopback_environment()})
        print(f"Ray cluster of {args.cluster_nodes} nodes at {state['address']}", flush=True)
    stack = LocalStack(root, base_env=base)
    urls = stack.up(timeout=300)
    try:
        secret = stack.secrets()["IFR_AUTH_SECRET"]
        token = issue_token(secret, "bench", ["evaluator"])
        with ModelClient(urls["model"], token) as model:
            served = args.base_version or model.models().serving
        print(f"load average at start: {os.getloadavg()}; runs start from {served}", flush=True)
        results = []
        with OrchestratorClient(urls["orchestrator"], token) as client:
            for setting, workers in [
                (s, int(w)) for s in args.settings.split(",") for w in args.rollout_workers.split(",")
            ]:
                request = RunRequest(
                    run_id=f"bench-{setting}-w{workers}",
                    rollout_workers=workers,
                    room_types=[args.room_type],
                    loops=args.loops,
                    interactions_per_loop=args.interactions,
                    ppo_setting=setting,  # type: ignore[arg-type]
                    epochs=args.epochs,
                    base_version=served,
                    max_train_scenes=args.max_train_scenes,
                    train=not args.no_train,
                    train_workers=args.train_workers,
                )
                client.start_run(request)
                results.append(wait(client, request.run_id or ""))
        for status in results:
            report(status)
        first = None
        for status in results:
            explored = sum(s.interactions for s in status.loops)
            rate = explored / max(1e-9, sum(s.explore_s for s in status.loops))
            first = first or rate
            nodes = sorted({n[:8] for s in status.loops for n in s.rollout_nodes})
            print(
                f"{status.run_id}: explore {rate:.1f} interactions/s (x{rate / first:.2f}), "
                f"nodes {nodes or 'in-process'}"
            )
        print(f"\nload average at end: {os.getloadavg()}")
    finally:
        stack.down()
        if cluster is not None:
            cluster.terminate()
            cluster.wait(timeout=60)


if __name__ == "__main__":
    main()
