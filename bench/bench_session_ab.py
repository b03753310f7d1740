"""Robot-session observations side by side on two codes: a model service of each checkout (``--before``,
``--after``: e.g. a `git worktree` at the commit before a change, and this one) started together, one
session per scene on each, observations alternating between them so the machine's load hits both alike.
Prints each one's server-side mean (the service's own histogram) and round-trip p50, and their ratio.

    python bench/bench_session_ab.py --before /path/to/worktree --after . --observations 300 --data-dir var/data
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bench_model_api as base  # noqa: E402

from services.common.auth import issue_token  # noqa: E402
from services.common.clients.model import ModelClient  # noqa: E402

ROUTE = "/v1/sessions/{session_id}/observations"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, required=True)
    parser.add_argument("--after", type=Path, default=Path("."))
    parser.add_argument("--observations", type=int, default=300, help="per code (60 per scene)")
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    args = parser.parse_args()
    args.objects, args.repeats = 70, 1
    trees = {"before": args.before.resolve(), "after": args.after.resolve()}
    with tempfile.TemporaryDirectory(prefix="bench-session-ab-") as tmp:
        stacks = {}
        try:
            for name, tree in trees.items():
                os.environ["PYTHONPATH"] = str(tree)  # the service process runs that checkout's code
                (Path(tmp) / name).mkdir()
                stacks[name] = base.start_stack(Path(tmp) / name, args)
            clients = {
                name: ModelClient(url, issue_token(secret, "bench", ["evaluator"]), timeout=300)
                for name, (_, _, url, secret) in stacks.items()
            }
            n_points = int(clients["after"].models().items[0].config["n_points"])
            scenes = base.scene_source(args.data_dir, args.objects, n_points)
            rng = np.random.default_rng(0)
            round_trips: dict[str, list[float]] = {name: [] for name in trees}
            for _ in range(max(1, args.observations // 60)):
                scene = next(scenes)
                sessions = {name: c.create_session(scene=scene, budget=args.objects) for name, c in clients.items()}
                for i in range(60):
                    changed = [int(j) for j in np.flatnonzero(rng.uniform(size=args.objects) > 0.95)]
                    for name, client in clients.items():
                        start = time.perf_counter()
                        client.observe(sessions[name].session_id, i, changed)
                        round_trips[name].append(time.perf_counter() - start)
            server = {
                name: base.server_mean(httpx.get(f"{url}/metrics").text, ROUTE)
                for name, (_, _, url, _) in stacks.items()
            }
        finally:
            for redis, pid, _, _ in stacks.values():
                base.stop(pid)
                redis.stop()
    print(f"robot-session observations, {args.objects} objects, preset {args.preset}, load {os.getloadavg()[0]:.1f}")
    for name in trees:
        rt = float(np.median(round_trips[name])) * 1e3
        mean, count = server[name] * 1e3, len(round_trips[name])
        print(f"{name:7s} {trees[name]}: server side mean {mean:6.2f} ms, round trip p50 {rt:6.2f} ms ({count})")
    print(f"after / before, server side: x{server['after'] / server['before']:.2f}")


if __name__ == "__main__":
    main()
