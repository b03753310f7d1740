"""Model-service replicas: robot sessions' posterior updates per second with one replica and with two,
side by side in one run, under the same concurrent load.

    .venv/bin/python bench/bench_model_replicas.py [--sessions 8] [--steps 30] [--objects 70] [--rounds 2]
        [--preset cpu] [--threads 1]

Starts a private redis-server and two real model services (``python -m services.model``) sharing it and
one model store (a random init of the preset; the arithmetic does not depend on the weights). Each round
runs the same work twice, alternating which comes first: ``--sessions`` robots, each on its own thread,
open a session on a scene of ``--objects`` random clouds and post ``--steps`` observations; once all on
replica A, once dealt over A and B (robot k on replica k mod 2, and each of its steps on the other
replica than the last, which sessions in Redis allow). Prints observations/s and the ratio. Figures, not
assertions.
"""

from __future__ import annotations

import argparse
import os
import secrets
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # idle torch threads must not spin on the shared cores

from services.common.auth import issue_token  # noqa: E402
from services.common.clients.model import ModelClient  # noqa: E402
from services.stack.processes import spawn, stop, wait_ready  # noqa: E402
from services.stack.redis_server import RedisServer, free_port  # noqa: E402


def start_replica(root: Path, k: int, redis_url: str, secret: str, args: argparse.Namespace) -> tuple[int, str]:
    port = free_port()
    env = {key: v for key, v in os.environ.items() if not key.startswith("IFR_")}
    env.update(
        IFR_REDIS_URL=redis_url,
        IFR_AUTH_SECRET=secret,
        IFR_MODEL_PORT=str(port),
        IFR_MODEL_STORE=str(root / "models"),  # shared: the second replica serves the first's version
        IFR_MODEL_REQUIRE_ENV="false",
        IFR_MODEL_THREADS=str(args.threads),
        IFR_MODEL_INIT_PRESET=args.preset,
        IFR_MODEL_SHIPPED_DIR=str(root / "no-shipped-model"),
        IFR_MODEL_INFERENCE_PER_MINUTE="1000000",  # a benchmark, not a participant: no rate limit
        IFR_MODEL_INFERENCE_BURST="100000",
        IFR_LOG_LEVEL="WARNING",
    )
    log = root / f"model-{k}.log"
    pid = spawn([sys.executable, "-m", "services.model"], env=env, log_path=log, pid_path=None)
    url = f"http://127.0.0.1:{port}"
    wait_ready(url, timeout=300, pid=pid, log_path=log)
    return pid, url


def scene(n: int, n_points: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "points": rng.uniform(-0.5, 0.5, (n, n_points, 3)).astype(np.float32),
        "centres": rng.uniform(-2.0, 2.0, (n, 3)).astype(np.float32),
        "scales": rng.uniform(0.1, 1.0, n).astype(np.float32),
    }


def run_load(urls: list[str], secret: str, scenes: list[dict[str, np.ndarray]], steps: int) -> float:
    """Observations per second of len(scenes) robots in parallel (sessions opened before the clock);
    each robot its own participant (a token may have only 2 requests in flight)."""
    tokens = [issue_token(secret, f"robot-{k}", ["participant"]) for k in range(len(scenes))]
    clients = [[ModelClient(url, tokens[k], timeout=300) for url in urls] for k in range(len(scenes))]
    states = [clients[k][k % len(urls)].create_session(scene=s, budget=steps) for k, s in enumerate(scenes)]
    rng = np.random.default_rng(0)
    changes = [
        [[int(j) for j in np.flatnonzero(rng.uniform(size=len(s["scales"])) > 0.95)] for _ in range(steps)]
        for s in scenes
    ]
    done = [0] * len(scenes)

    def robot(k: int) -> None:
        state = states[k]
        for t in range(steps):
            client = clients[k][(k + t + 1) % len(urls)]  # never the replica of the last step
            state = client.observe(state.session_id, state.next_object or 0, changes[k][t])
            done[k] += 1

    threads = [threading.Thread(target=robot, args=(k,)) for k in range(len(scenes))]
    started = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - started
    for row in clients:
        for c in row:
            c.close()
    return sum(done) / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=8)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--objects", type=int, default=70)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per replica")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-replicas-") as tmp:
        root = Path(tmp)
        redis = RedisServer(root / "redis", free_port(), secrets.token_urlsafe(16))
        redis.start()
        secret = secrets.token_urlsafe(32)
        pids: list[int] = []
        try:
            first = start_replica(root, 0, redis.url, secret, args)
            pids.append(first[0])
            second = start_replica(root, 1, redis.url, secret, args)  # after: it finds the first's version
            pids.append(second[0])
            token = issue_token(secret, "bench", ["participant"])
            n_points = int(ModelClient(first[1], token).models().items[0].config["n_points"])
            print(
                f"{args.sessions} robots x {args.steps} observations, {args.objects} objects, preset {args.preset}, "
                f"{args.threads} torch thread(s) per replica, {os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}"
            )
            for r in range(args.rounds):
                scenes = [scene(args.objects, n_points, 1000 * r + k) for k in range(args.sessions)]
                order = [("1 replica", [first[1]]), ("2 replicas", [first[1], second[1]])]
                rates = {
                    name: run_load(urls, secret, scenes, args.steps)
                    for name, urls in (order if r % 2 == 0 else order[::-1])
                }
                one, two = rates["1 replica"], rates["2 replicas"]
                print(
                    f"round {r + 1}: 1 replica {one:.1f} obs/s, 2 replicas {two:.1f} obs/s, x{two / one:.2f} "
                    f"(load {os.getloadavg()[0]:.1f})"
                )
        finally:
            for pid in pids:
                stop(pid)
            redis.stop()


if __name__ == "__main__":
    main()
