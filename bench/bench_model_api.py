"""Model service over HTTP against the in-process Predictor, side by side in one run.

    .venv/bin/python bench/bench_model_api.py [--objects 70] [--repeats 7] [--threads 2] [--presets cpu,paper]
        [--data-dir var/data]

Per preset, starts a private redis-server and a real model service (``python -m services.model``,
fresh store, no shipped model: a random-init version of the preset), then measures with the
binary encoding, on scenes of real benchmark objects (test scenes of every room type, built where
`--data-dir` lacks them; each cloud used once, so neither the feature cache nor the per-cloud
sampling cache can answer), every scene made before its clock starts:
  (a) scene prior of a new scene (every request encodes its N objects), end to end over HTTP;
  (b) the same scene again (the encoder-feature cache answers);
  (c) a robot-session posterior update (POST an observation): round trip, and server side from the
      service's own latency histogram;
and the same work on a Predictor in this process, alternating with the HTTP requests so the load of
a shared machine hits both alike; printed as ratios.
Figures, not assertions.
"""

from __future__ import annotations

import argparse
import itertools
import os
import re
import secrets
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# Before torch loads OpenMP (the service inherits it): with the default policy the idle side's
# threads spin and take the cores the measuring side needs, which made whichever ran second look
# several times slower. OMP_WAIT_POLICY=ACTIVE python bench/... shows that.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from services.common.auth import issue_token  # noqa: E402
from services.common.clients.model import ModelClient  # noqa: E402
from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.model.predictor import Predictor  # noqa: E402
from services.model.store import ModelStore  # noqa: E402
from services.stack.processes import spawn, stop, wait_ready  # noqa: E402
from services.stack.redis_server import RedisServer, free_port  # noqa: E402


def synthetic_scene(n: int, n_points: int, seed: int) -> dict[str, np.ndarray]:
    """Unit-sized clouds (spheres, discs, rods), centres in a 6 x 6 x 2.5 m room."""
    rng = np.random.default_rng(seed)
    clouds = []
    for k in range(n):
        p = rng.normal(size=(n_points, 3))
        if k % 3 == 0:
            p /= np.linalg.norm(p, axis=1, keepdims=True)
        elif k % 3 == 1:
            p[:, 2] *= 0.02
        else:
            p[:, 1:] *= 0.03
        clouds.append((0.5 * p / np.abs(p).max()).astype(np.float32))
    centres = rng.uniform([0, 0, 0], [6, 6, 2.5], (n, 3)).astype(np.float32)
    return {"points": np.stack(clouds), "centres": centres, "scales": rng.uniform(0.1, 1.5, n).astype(np.float32)}


def scene_source(data_dir: Path, n: int, n_points: int) -> Iterator[dict[str, np.ndarray]]:
    """New scenes of n objects, forever: the benchmark's test scenes in a seeded order, their
    objects taken n at a time (no cloud repeats until all 17k are used), centres and scales as
    their scenes place them; synthetic_scene for a preset whose clouds are not 2,048 points."""
    store = BenchmarkStore(data_dir)
    scenes = store.list_scenes(split="test") if n_points == 2048 else []
    if not scenes:
        print(f"{n_points}-point clouds: synthetic scenes")
        yield from (synthetic_scene(n, n_points, seed) for seed in itertools.count())
        return
    print(f"real clouds: the test scenes of {data_dir}")
    order = np.random.default_rng(0).permutation(len(scenes))
    pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for i in itertools.cycle(order):
        sc = store.load(scenes[int(i)].scene_id)
        pending += zip(sc.points, np.asarray(sc.centres), np.asarray(sc.scales).reshape(-1), strict=True)
        while len(pending) >= n:
            taken, pending = pending[:n], pending[n:]
            points, centres, scales = (np.stack([t[k] for t in taken]).astype(np.float32) for k in range(3))
            yield {"points": points, "centres": centres, "scales": scales}


def timed(fn: Callable[[int], object], repeats: int) -> list[float]:
    out = []
    for k in range(repeats):
        started = time.perf_counter()
        fn(k)
        out.append(time.perf_counter() - started)
    return out


def p50(xs: list[float]) -> float:
    return statistics.median(xs)


def server_mean(metrics: str, route: str) -> float:
    """Mean server-side seconds of a route, from the service's Prometheus histogram."""

    def value(kind: str) -> float:
        pattern = rf'ifr_http_request_seconds_{kind}\{{[^}}]*route="{re.escape(route)}"[^}}]*\}} ([0-9.e+-]+)'
        return sum(float(m) for m in re.findall(pattern, metrics))

    count = value("count")
    return value("sum") / count if count else float("nan")


def start_stack(root: Path, args: argparse.Namespace) -> tuple[RedisServer, int, str, str]:
    redis = RedisServer(root / "redis", free_port(), secrets.token_urlsafe(16))
    redis.start()
    secret, port = secrets.token_urlsafe(32), free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
    env.update(
        IFR_REDIS_URL=redis.url,
        IFR_AUTH_SECRET=secret,
        IFR_MODEL_PORT=str(port),
        IFR_MODEL_STORE=str(root / "models"),
        IFR_MODEL_REQUIRE_ENV="false",
        IFR_MODEL_THREADS=str(args.threads),
        IFR_MODEL_INIT_PRESET=args.preset,
        IFR_MODEL_SHIPPED_DIR=str(root / "no-shipped-model"),
        IFR_MODEL_INFERENCE_PER_MINUTE="100000",  # a benchmark, not a participant: no rate limit
        IFR_LOG_LEVEL="WARNING",
        PYTHONUNBUFFERED="1",
    )
    pid = spawn([sys.executable, "-m", "services.model"], env=env, log_path=root / "model.log", pid_path=None)
    url = f"http://127.0.0.1:{port}"
    wait_ready(url, timeout=300, pid=pid, log_path=root / "model.log")
    return redis, pid, url, secret


def local_prior(predictor: Predictor, s: dict[str, np.ndarray]) -> None:
    feats = predictor.encode(s["points"])
    predictor.scene_prior(feats, s["centres"], s["scales"], predictor.binary_prior(feats))


def bench_priors(client: ModelClient, predictor: Predictor, scenes: Iterator[dict[str, np.ndarray]], repeats: int):
    """New scenes, alternately over HTTP and in process (the machine's load hits both alike); then
    one seen scene over HTTP. Every scene is new to whoever measures it: no cache helps."""
    client.prior(scene=next(scenes))  # warm-up: first-call allocations
    local_prior(predictor, next(scenes))
    http, local = [], []
    for _ in range(repeats):
        remote, here = next(scenes), next(scenes)
        http += timed(lambda _: client.prior(scene=remote), 1)  # noqa: B023
        local += timed(lambda _: local_prior(predictor, here), 1)  # noqa: B023
    seen = next(scenes)
    client.prior(scene=seen)
    cached = timed(lambda _: client.prior(scene=seen), repeats)
    return {"cold": http, "cached": cached}, {"cold": local}


def bench_posteriors(client: ModelClient, predictor: Predictor, s: dict[str, np.ndarray], repeats: int):
    """Session observations over HTTP (server side from the service's histogram) and the same
    posterior on the Predictor with cached features."""
    n = s["points"].shape[0]
    state = client.create_session(scene=s, budget=n)  # the default 10% would end the session early
    rng = np.random.default_rng(0)
    order = [int(i) for i in rng.permutation(n)][: min(n, 5 * repeats)]

    def observe(k: int) -> None:
        client.observe(state.session_id, order[k], [int(j) for j in np.flatnonzero(rng.uniform(size=n) > 0.95)])

    http = timed(observe, len(order))
    feats = predictor.encode(s["points"])
    rb = predictor.binary_prior(feats)
    observed: dict[int, np.ndarray] = {}

    def posterior(k: int) -> None:
        observed[order[k]] = np.asarray(rng.uniform(size=n) > 0.95, dtype=np.float32)
        predictor.posterior(feats, s["centres"], s["scales"], rb, observed)

    return http, timed(posterior, len(order))


def report(http: dict[str, list[float]], local: dict[str, list[float]], server: dict[str, float], args) -> None:
    ms = 1000.0
    print(
        f"\nOMP_WAIT_POLICY={os.environ['OMP_WAIT_POLICY']}, "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cpus"
    )
    print(
        f"model service, {args.objects} objects, preset {args.preset}, {args.threads} torch threads, "
        f"binary encoding, p50 over {args.repeats} (posterior: {len(http['observe'])}) requests"
    )
    print(f"{'':44s}{'HTTP':>12s}{'in-process':>14s}{'ratio':>8s}")
    rows = [
        ("scene prior, new scene (encode N + R^b + R^s)", p50(http["cold"]), p50(local["cold"])),
        ("scene prior, seen scene (feature cache)", p50(http["cached"]), p50(local["cold"])),
        ("posterior update: session round trip", p50(http["observe"]), p50(local["posterior"])),
        ("posterior update: server side (mean)", server["observe"], p50(local["posterior"])),
    ]
    for name, a, b in rows:
        print(f"{name:44s}{a * ms:10.1f}ms{b * ms:12.1f}ms{a / b:8.2f}")
    print(f"{'scene prior, server side (mean, all)':44s}{server['prior'] * ms:10.1f}ms")
    print("targets: scene prior p50 over HTTP <= 50 ms (cpu preset), <= 500 ms (paper); posterior < 10 ms server side")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=70)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--presets", default="cpu,paper", help="comma-separated: cpu, paper, tiny")
    parser.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    args = parser.parse_args()
    for preset in args.presets.split(","):
        run_preset(argparse.Namespace(**{**vars(args), "preset": preset}))


def run_preset(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-model-api-") as tmp:
        root = Path(tmp)
        redis, pid, url, secret = start_stack(root, args)
        try:
            client = ModelClient(url, issue_token(secret, "bench", ["participant"]), timeout=300)
            page = client.models()
            n_points = int(page.items[0].config["n_points"])
            predictor = Predictor(ModelStore(root / "models").load(str(page.serving)), threads=args.threads)
            scenes = scene_source(args.data_dir, args.objects, n_points)
            http, local = bench_priors(client, predictor, scenes, args.repeats)
            http["observe"], local["posterior"] = bench_posteriors(client, predictor, next(scenes), args.repeats)
            metrics = httpx.get(f"{url}/metrics").text
            server = {
                "observe": server_mean(metrics, "/v1/sessions/{session_id}/observations"),
                "prior": server_mean(metrics, "/v1/priors"),
            }
        finally:
            stop(pid)
            redis.stop()
    report(http, local, server, args)


if __name__ == "__main__":
    main()
