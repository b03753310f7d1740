"""Robot sessions over the websocket and over REST, side by side in one run: observation latency p50 /
p95 with one client and with 8 at once (each its own participant token), on one model service.

    python bench/bench_session_socket.py --data-dir var/data [--preset cpu] [--observations 40]

Each client plays its own 70-object scene (real test clouds when the cache has them): a session, then
``--observations`` observations; the latency is the client's round trip per observation. Clients of one
round start together; websocket and REST rounds alternate, so the machine's load hits both alike.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bench_model_api as base  # noqa: E402

from services.common.auth import issue_token  # noqa: E402
from services.common.clients.model import ModelClient  # noqa: E402
from services.common.clients.session_socket import SessionSocket  # noqa: E402


def rest_player(url: str, token: str, scene: dict, n_obs: int, out: list[float]) -> None:
    client = ModelClient(url, token, timeout=300)
    state = client.create_session(scene=scene, budget=n_obs)
    for i in range(n_obs):
        start = time.perf_counter()
        state = client.observe(state.session_id, i, [(i + 1) % len(scene["centres"])])
        out.append(time.perf_counter() - start)


def socket_player(url: str, token: str, scene: dict, n_obs: int, out: list[float]) -> None:
    with SessionSocket(url, token, timeout_s=300) as socket:
        socket.start(scene=scene, budget=n_obs)
        for i in range(n_obs):
            start = time.perf_counter()
            socket.observe(i, [(i + 1) % len(scene["centres"])])
            out.append(time.perf_counter() - start)


def round_of(player: Callable, url: str, secret: str, scenes: list[dict], n_obs: int) -> list[float]:
    """Every scene's client at once (a barrier starts them together); all their latencies."""
    latencies: list[list[float]] = [[] for _ in scenes]
    barrier = threading.Barrier(len(scenes))

    def run(k: int) -> None:
        token = issue_token(secret, f"robot{k}", ["participant"])
        barrier.wait()
        player(url, token, scenes[k], n_obs, latencies[k])

    threads = [threading.Thread(target=run, args=(k,)) for k in range(len(scenes))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return [x for xs in latencies for x in xs]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--observations", type=int, default=40, help="per client and round")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    args = parser.parse_args()
    args.objects, args.repeats = 70, 1
    results: dict[tuple[str, int], list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-session-socket-") as tmp:
        redis, pid, url, secret = base.start_stack(Path(tmp), args)
        try:
            n_points = int(
                ModelClient(url, issue_token(secret, "b", ["participant"])).models().items[0].config["n_points"]
            )
            source = base.scene_source(args.data_dir, args.objects, n_points)
            scenes = [next(source) for _ in range(args.clients)]
            for _ in range(args.rounds):
                for clients in (1, args.clients):
                    for name, player in (("websocket", socket_player), ("REST", rest_player)):
                        lat = round_of(player, url, secret, scenes[:clients], args.observations)
                        results.setdefault((name, clients), []).extend(lat)
        finally:
            base.stop(pid)
            redis.stop()
    print(f"robot-session observations, {args.objects} objects, preset {args.preset}, "
          f"{args.observations} per client and round, {args.rounds} rounds, load {os.getloadavg()[0]:.1f}")  # fmt: skip
    print(f"{'protocol':<10} {'clients':>7} {'p50 ms':>8} {'p95 ms':>8} {'n':>5}")
    for (name, clients), lat in sorted(results.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        p50, p95 = np.percentile(lat, 50) * 1e3, np.percentile(lat, 95) * 1e3
        print(f"{name:<10} {clients:>7} {p50:8.2f} {p95:8.2f} {len(lat):>5}")
    for clients in (1, args.clients):
        ws, rest = np.median(results[("websocket", clients)]), np.median(results[("REST", clients)])
        print(f"{clients} client(s): websocket p50 / REST p50 = x{ws / rest:.2f}")


if __name__ == "__main__":
    main()
