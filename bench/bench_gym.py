"""The Gymnasium env over the real services: steps per second of one env and of a vector of envs.

    .venv/bin/python bench/bench_gym.py [--data-dir DIR] [--steps 300] [--vector 4] [--preset cpu]

Starts a private redis-server, the env service and a model service (a random init of the preset: the
arithmetic does not depend on the weights), on loopback, with the service's default limits and a
training-fit participant token (its own inference limits, as `ifr token issue --inference-per-minute
60000 --inference-in-flight 8` writes them), so that a training loop's rate is what is measured.
Random masked actions, a 20% budget, episodes reset as they end. Measures, side by side in one run:
  (a) one remote env, no belief provider (reward 0): one env call a step;
  (b) one remote env with the model service as belief provider (the paper's reward): one posterior
      call and one env call a step; every reset most likely a scene new to the model (its encoding);
  (b') the same on a training set of ``--training-scenes`` scenes played before (a training run's
      steady state: the model service has their encodings cached);
  (c) ``gymnasium.vector.SyncVectorEnv`` and ``AsyncVectorEnv`` of ``--vector`` envs as in (b), total
      steps/s over the vector;
and prints steps/s. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import secrets
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import gymnasium as gym  # noqa: E402

from services.common.auth import TokenLimits, issue_token  # noqa: E402
from services.common.clients.env import EnvClient  # noqa: E402
from services.env.gym_env import make_env  # noqa: E402
from services.stack.processes import spawn, stop, wait_ready  # noqa: E402
from services.stack.redis_server import RedisServer, free_port  # noqa: E402


def start(root: Path, args: argparse.Namespace) -> tuple[list[int], RedisServer, dict[str, str]]:
    redis = RedisServer(root / "redis", free_port(), secrets.token_urlsafe(16))
    redis.start()
    secret = secrets.token_urlsafe(32)
    env_port, model_port = free_port(), free_port()
    base = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
    base.update(
        IFR_REDIS_URL=redis.url, IFR_AUTH_SECRET=secret, IFR_LOG_LEVEL="WARNING", IFR_DATA_DIR=str(args.data_dir)
    )
    env_env = {**base, "IFR_ENV_PORT": str(env_port), "IFR_ENV_SCENE_BUILDS_PER_HOUR": "100000"}
    model_env = {
        **base,
        "IFR_MODEL_PORT": str(model_port),
        "IFR_ENV_URL": f"http://127.0.0.1:{env_port}",
        "IFR_MODEL_STORE": str(root / "models"),
        "IFR_MODEL_INIT_PRESET": args.preset,
        "IFR_MODEL_SHIPPED_DIR": str(root / "none"),
    }
    pids = [spawn([sys.executable, "-m", "services.env"], env=env_env, log_path=root / "env.log", pid_path=None)]
    wait_ready(f"http://127.0.0.1:{env_port}", timeout=120, pid=pids[0], log_path=root / "env.log")
    pids.append(
        spawn([sys.executable, "-m", "services.model"], env=model_env, log_path=root / "model.log", pid_path=None)
    )
    wait_ready(f"http://127.0.0.1:{model_port}", timeout=300, pid=pids[1], log_path=root / "model.log")
    urls = {
        "env_url": f"http://127.0.0.1:{env_port}",
        "model_url": f"http://127.0.0.1:{model_port}",
        "token": issue_token(secret, "bench", ["participant"], limits=TokenLimits(60_000.0, 1_000, 8)),
    }
    return pids, redis, urls


def kwargs(urls: dict[str, str], beliefs: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"env_url": urls["env_url"], "token": urls["token"], "split": "test",
                           "room_type": "bathroom", "budget_fraction": 0.2, "max_objects": 100}  # fmt: skip
    if beliefs:
        out["model_url"] = urls["model_url"]
    return out


def one_env(urls: dict[str, str], beliefs: bool, steps: int, scene_ids: list[str] | None = None) -> float:
    """Steps/s of one env. ``scene_ids``: a training set the env cycles through, played untimed for
    ``2 * steps`` steps first, so every reset finds its scene's encoding cached (a training run's steady
    state, its scenes seen every epoch); without it every reset is most likely a scene new to the model."""
    env = make_env(**kwargs(urls, beliefs), **({"scene_ids": scene_ids} if scene_ids else {}))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    env.step(int(rng.choice(np.flatnonzero(env.action_masks()[:-1]))))  # warm: scene, features, first posterior
    if scene_ids:
        _play(env, rng, 2 * steps)
    started = time.perf_counter()
    _play(env, rng, steps)
    elapsed = time.perf_counter() - started
    env.close()
    return steps / elapsed


def _play(env: Any, rng: np.random.Generator, steps: int) -> None:
    done = 0
    while done < steps:
        mask = env.action_masks()[:-1]
        if not mask.any():
            env.reset()
            continue
        _, _, terminated, truncated, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
        done += 1
        if terminated or truncated:
            env.reset()


def vector_env(urls: dict[str, str], n: int, steps: int, asynchronous: bool) -> float:
    fns = [lambda: make_env(**kwargs(urls, True)) for _ in range(n)]
    vec = gym.vector.AsyncVectorEnv(fns) if asynchronous else gym.vector.SyncVectorEnv(fns)
    rng = np.random.default_rng(0)
    obs, _ = vec.reset(seed=list(range(n)))
    done = 0
    started = time.perf_counter()
    while done < steps:
        masks = obs["action_mask"][:, :-1].astype(bool)
        actions = [int(rng.choice(np.flatnonzero(m))) if m.any() else masks.shape[1] for m in masks]
        obs, _, _, _, _ = vec.step(actions)  # autoreset: ended episodes start again on the next step
        done += n
    elapsed = time.perf_counter() - started
    vec.close()
    return done / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--vector", type=int, default=4)
    parser.add_argument("--preset", default="cpu")
    parser.add_argument(
        "--training-scenes", type=int, default=10, help="(b'): the scenes a training run cycles through"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-gym-") as tmp:
        pids, redis, urls = start(Path(tmp), args)
        try:
            print(
                f"{os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}; bathroom test scenes, 20% budget, "
                "random masked actions"
            )
            print(f"(a) one env, no beliefs:            {one_env(urls, False, args.steps):7.1f} steps/s")
            print(f"(b) one env, model beliefs:         {one_env(urls, True, args.steps):7.1f} steps/s")
            with EnvClient(urls["env_url"], urls["token"]) as client:
                page = client.list_scenes(split="test", room_type="bathroom", limit=args.training_scenes)
            ids = [s.scene_id for s in page.items]
            rate = one_env(urls, True, args.steps, ids)
            print(f"(b') one env, model beliefs, {len(ids)} training scenes seen before: {rate:7.1f} steps/s")
            for asynchronous in (False, True):
                name = "AsyncVectorEnv" if asynchronous else "SyncVectorEnv"
                rate = vector_env(urls, args.vector, args.steps, asynchronous)
                print(f"(c) {name} x{args.vector}, model beliefs: {rate:7.1f} steps/s")
        finally:
            for pid in reversed(pids):
                stop(pid)
            redis.stop()


if __name__ == "__main__":
    main()
