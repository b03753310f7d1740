"""Environment service speed: one interaction's server-side latency, one uvicorn worker's interaction
throughput from a concurrent loopback client, each side by side with a FastAPI endpoint returning a
constant (the framework's ceiling on this machine), and a 70-object scene served in binary.

    .venv/bin/python bench/bench_env.py [--data-dir DIR] [--connections 16] [--requests 12000]

Starts its own redis-server (private port, AOF), the env service as ``python -m services.env`` and the
ceiling app, all on loopback; prints figures, asserts nothing. The load generator speaks raw HTTP/1.1
over keep-alive sockets so that the client, not being httpx, costs little of the shared CPU.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import secrets
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from fastapi import FastAPI, Response
from pydantic import BaseModel

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.common.auth import issue_token  # noqa: E402
from services.stack.processes import spawn, stop, wait_ready  # noqa: E402
from services.stack.redis_server import RedisServer, free_port  # noqa: E402

CONSTANT = b'{"object_id":0,"changed":[],"repeated":false,"budget_left":1,"truncated":false}'


class Body(BaseModel):
    object_id: int


def ceiling_app() -> FastAPI:
    """The framework's ceiling: a bare FastAPI POST reading the same body and returning a constant."""
    app = FastAPI()

    @app.post("/constant")
    async def constant(body: Body) -> Response:
        return Response(CONSTANT, media_type="application/json")

    return app


def serve_ceiling(port: int) -> None:
    import uvicorn

    uvicorn.run(ceiling_app(), host="127.0.0.1", port=port, log_level="warning", access_log=False)


def _request(path: str, body: bytes, token: str) -> bytes:
    return (
        f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {token}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
    ).encode() + body


async def _connection(port: int, requests: list[bytes], latencies: list[float]) -> int:
    """Send ``requests`` one after another on one keep-alive connection; the number of non-200s."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    failures = 0
    try:
        for request in requests:
            started = time.perf_counter()
            writer.write(request)
            head = await reader.readuntil(b"\r\n\r\n")
            length = next(
                int(line.split(b":", 1)[1])
                for line in head.split(b"\r\n")
                if line.lower().startswith(b"content-length:")
            )
            await reader.readexactly(length)
            latencies.append(time.perf_counter() - started)
            failures += not head.startswith(b"HTTP/1.1 200")
    finally:
        writer.close()
    return failures


async def _load(port: int, per_connection: list[list[bytes]]) -> dict[str, float]:
    latencies: list[float] = []
    started = time.perf_counter()
    failures = await asyncio.gather(*(_connection(port, reqs, latencies) for reqs in per_connection))
    elapsed = time.perf_counter() - started
    return {
        "rps": len(latencies) / elapsed,
        "p50_ms": statistics.median(latencies) * 1e3,
        "failures": float(sum(failures)),
        "n": float(len(latencies)),
    }


def _episodes(
    url: str, token: str, scene_id: str, count: int, budget: int, replay_stream: str | None = None
) -> list[str]:
    with httpx.Client(base_url=url, headers={"authorization": f"Bearer {token}"}, timeout=30) as client:
        body: dict[str, Any] = {"scene_id": scene_id, "budget": budget}
        if replay_stream is not None:
            body["replay_stream"] = replay_stream
        return [client.post("/v1/episodes", json=body).json()["episode_id"] for _ in range(count)]


def _redis_calls(url: str) -> np.ndarray:
    """(scripts sent, commands run) so far, from INFO commandstats: every interaction's work is a script
    (EVALSHA, one round trip), and commandstats also counts the calls a script makes inside."""
    import redis

    with redis.Redis.from_url(url) as client:
        stats = client.info("commandstats")
    scripts = sum(int(s["calls"]) for name, s in stats.items() if name in ("cmdstat_evalsha", "cmdstat_eval"))
    return np.array([scripts, sum(int(s["calls"]) for s in stats.values())])


def _interaction_requests(episode_ids: list[str], num_objects: int, token: str, connections: int) -> list[list[bytes]]:
    """Every request a NEW interaction (budget = N, objects 0..N-1 in turn), episodes dealt to connections."""
    per: list[list[bytes]] = [[] for _ in range(connections)]
    for k, episode_id in enumerate(episode_ids):
        path = f"/v1/episodes/{episode_id}/interactions"
        for i in range(num_objects):
            per[k % connections].append(_request(path, b'{"object_id":%d}' % i, token))
    return per


async def _asgi_latency(app: Any, path: str, bodies: list[bytes], token: str) -> float:
    """p50 (ms) of calling the ASGI app directly: middleware, auth, routing, Redis; no HTTP parsing."""
    headers = [(b"authorization", f"Bearer {token}".encode()), (b"content-type", b"application/json")]
    times: list[float] = []
    for body in bodies:
        scope = {
            "type": "http",
            "asgi": {"version": "3.0"},
            "http_version": "1.1",
            "method": "POST",
            "scheme": "http",
            "path": path,
            "raw_path": path.encode(),
            "query_string": b"",
            "root_path": "",
            "headers": [*headers, (b"content-length", str(len(body)).encode())],
            "client": ("127.0.0.1", 1),
            "server": ("127.0.0.1", 80),
            "state": {},
        }
        status: list[int] = []

        async def receive(body: bytes = body) -> dict[str, Any]:
            return {"type": "http.request", "body": body, "more_body": False}

        async def send(message: dict[str, Any], status: list[int] = status) -> None:
            if message["type"] == "http.response.start":
                status.append(message["status"])

        started = time.perf_counter()
        await app(scope, receive, send)
        times.append(time.perf_counter() - started)
        assert status == [200], status
    return statistics.median(times) * 1e3


async def _server_side(env: dict[str, str], token: str, scene_id: str, n: int, rounds: int) -> dict[str, float]:
    from services.env.config import EnvSettings
    from services.env.main import create_app

    settings = EnvSettings.model_validate(
        {k: env[f"IFR_{k.upper()}"] for k in ("redis_url", "auth_secret", "data_dir")} | {"log_level": "WARNING"}
    )
    app = create_app(settings)
    async with app.router.lifespan_context(app):
        store = app.state.episodes
        result = {"env_p50_ms": 0.0, "ceiling_p50_ms": 0.0}
        samples = []
        for _ in range(rounds):
            facts = await store.create(scene_id=scene_id, owner="bench", num_objects=n, budget=n, replay_stream=None)
            path = f"/v1/episodes/{facts.episode_id}/interactions"
            samples.append(await _asgi_latency(app, path, [b'{"object_id":%d}' % i for i in range(n)], token))
        result["env_p50_ms"] = statistics.median(samples)
        ceiling = ceiling_app()
        result["ceiling_p50_ms"] = await _asgi_latency(ceiling, "/constant", [b'{"object_id":1}'] * n * rounds, token)
    return result


def _scene_timing(url: str, token: str, scene_id: str, repeats: int = 20) -> dict[str, float]:
    headers = {"authorization": f"Bearer {token}", "accept": "application/x-safetensors"}
    with httpx.Client(base_url=url, headers=headers, timeout=60) as client:
        started = time.perf_counter()
        size = len(client.get(f"/v1/scenes/{scene_id}").content)
        cold = time.perf_counter() - started
        times = []
        for _ in range(repeats):
            started = time.perf_counter()
            response = client.get(f"/v1/scenes/{scene_id}")
            times.append(time.perf_counter() - started)
            assert response.status_code == 200
    return {"cold_ms": cold * 1e3, "warm_p50_ms": statistics.median(times) * 1e3, "bytes": float(size)}


def _pick_scene(data_dir: Path) -> tuple[str, int]:
    from services.env.benchmark.store import BenchmarkStore

    scenes = BenchmarkStore(data_dir).list_scenes()
    exact = [s for s in scenes if s.num_objects == 70]
    best = exact[0] if exact else max(scenes, key=lambda s: s.num_objects)
    return best.scene_id, best.num_objects


def _run(args: argparse.Namespace, root: Path, run: Callable[..., Coroutine[Any, Any, None]]) -> None:
    redis = RedisServer(root / "redis", free_port(), secrets.token_urlsafe(16))
    redis.start()
    secret = secrets.token_urlsafe(32)
    token = issue_token(secret, "bench", ["participant"])
    env_port, ceiling_port = free_port(), free_port()
    env = {
        **os.environ,
        "IFR_REDIS_URL": redis.url,
        "IFR_AUTH_SECRET": secret,
        "IFR_DATA_DIR": str(args.data_dir),
        "IFR_ENV_PORT": str(env_port),
        "IFR_LOG_LEVEL": "WARNING",
        "OMP_NUM_THREADS": "1",
    }
    pids = [
        spawn([sys.executable, "-m", "services.env"], env=env, log_path=root / "env.log", pid_path=None),
        spawn(
            [sys.executable, __file__, "--serve-ceiling", str(ceiling_port)],
            env=env,
            log_path=root / "ceiling.log",
            pid_path=None,
        ),
    ]
    try:
        env_url, ceiling_url = f"http://127.0.0.1:{env_port}", f"http://127.0.0.1:{ceiling_port}"
        wait_ready(env_url, timeout=120, pid=pids[0], log_path=root / "env.log")
        _wait_up(ceiling_url + "/docs")
        asyncio.run(run(args, env, env_url, env_port, ceiling_port, token))
    finally:
        for pid in pids:
            stop(pid)
        redis.stop()


def _wait_up(url: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if httpx.get(url, timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.2)
    raise RuntimeError(f"{url} did not come up")


async def _measure(
    args: argparse.Namespace, env: dict[str, str], env_url: str, env_port: int, ceiling_port: int, token: str
) -> None:
    scene_id, n = _pick_scene(args.data_dir)
    scene = _scene_timing(env_url, token, scene_id)
    per_episode = n
    episodes = _episodes(env_url, token, scene_id, max(1, args.requests // per_episode), per_episode)
    calls_before = _redis_calls(env["IFR_REDIS_URL"])
    env_load = await _load(env_port, _interaction_requests(episodes, n, token, args.connections))
    commands = {"plain": (_redis_calls(env["IFR_REDIS_URL"]) - calls_before) / env_load["n"]}
    evaluator = issue_token(env["IFR_AUTH_SECRET"], "bench", ["evaluator"])
    recorded = _episodes(env_url, evaluator, scene_id, 5, per_episode, replay_stream="bench")
    calls_before = _redis_calls(env["IFR_REDIS_URL"])
    replayed = await _load(env_port, _interaction_requests(recorded, n, evaluator, 5))
    commands["replay"] = (_redis_calls(env["IFR_REDIS_URL"]) - calls_before) / replayed["n"]
    env_load["commands"] = commands
    total = int(env_load["n"])
    ceiling_reqs = [_request("/constant", b'{"object_id":1}', token)] * (total // args.connections)
    ceiling_load = await _load(ceiling_port, [ceiling_reqs] * args.connections)
    server = await _server_side(env, token, scene_id, n, rounds=5)
    _report(scene_id, n, scene, env_load, ceiling_load, server, args)


def _report(
    scene_id: str, n: int, scene: dict, env_load: dict, ceiling_load: dict, server: dict, args: argparse.Namespace
) -> None:
    env_ms, ceiling_ms = server["env_p50_ms"], server["ceiling_p50_ms"]
    rows = {
        "scene": f"{scene_id} ({n} objects), {scene['bytes'] / 1e6:.2f} MB binary",
        "scene binary GET, warm p50 (ms)  [target < 20]": (
            f"{scene['warm_p50_ms']:.2f}  (cold, first load: {scene['cold_ms']:.1f})"
        ),
        "interaction server-side p50 (ms) [target < 2]": (
            f"env {env_ms:.3f}   ceiling {ceiling_ms:.3f}   ratio env/ceiling {env_ms / ceiling_ms:.2f}"
        ),
        f"throughput, 1 worker, {args.connections} conns (req/s) [target >= 1500]": (
            f"env {env_load['rps']:.0f}   ceiling {ceiling_load['rps']:.0f}   "
            f"ratio env/ceiling {env_load['rps'] / ceiling_load['rps']:.2f}"
        ),
        "client-observed p50 under load (ms)": f"env {env_load['p50_ms']:.2f}   ceiling {ceiling_load['p50_ms']:.2f}",
        "Redis per interaction: scripts sent (commands run inside and out)": (
            "{:.2f} ({:.2f}); with a replay stream {:.2f} ({:.2f})".format(
                *env_load["commands"]["plain"], *env_load["commands"]["replay"]
            )
        ),
        "requests / non-200": (
            f"env {env_load['n']:.0f}/{env_load['failures']:.0f}   "
            f"ceiling {ceiling_load['n']:.0f}/{ceiling_load['failures']:.0f}"
        ),
    }
    print(json.dumps({"cpu_count": os.cpu_count(), "loadavg_1_5_15": os.getloadavg()}))
    for key, value in rows.items():
        print(f"{key:<72} {value}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data-dir", type=Path, default=None, help="benchmark data dir (default: the store's)")
    parser.add_argument("--connections", type=int, default=16)
    parser.add_argument("--requests", type=int, default=12_000, help="interactions in the throughput run")
    parser.add_argument("--serve-ceiling", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve_ceiling is not None:
        serve_ceiling(args.serve_ceiling)
        return
    if args.data_dir is None:
        from services.env.benchmark.store import default_data_dir

        args.data_dir = default_data_dir()
    with tempfile.TemporaryDirectory(prefix="bench-env-") as tmp:
        _run(args, Path(tmp), _measure)


if __name__ == "__main__":
    main()
