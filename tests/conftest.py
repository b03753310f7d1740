"""Fixtures for every suite: a real redis-server on a free port (and, for the tests that ask, a local
Redis Cluster), tokens, a shared benchmark data dir, and real service processes started with the same
code as `make up`."""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from services.common.auth import issue_token
from services.stack.local import PREFIXES, URL_VARS, LocalStack, address
from services.stack.processes import alive, stop, wait_ready
from services.stack.redis_server import RedisServer, free_port
from tests.redis_cluster import LocalRedisCluster, cluster_unsupported


@pytest.fixture(scope="session")
def redis_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RedisServer]:
    server = RedisServer(tmp_path_factory.mktemp("redis"), free_port(), secrets.token_urlsafe(16))
    server.start()
    yield server
    server.stop()


@pytest.fixture
def redis_url(redis_server: RedisServer) -> str:
    """The test Redis, running (a test may have stopped it) and empty."""
    if redis_server.pid is None or not alive(redis_server.pid):
        redis_server.start()
    import redis as redis_sync

    client = redis_sync.Redis.from_url(redis_server.url)
    client.flushall()
    client.close()
    return redis_server.url


@pytest.fixture(scope="session")
def redis_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalRedisCluster]:
    """A 3-master Redis Cluster on loopback (tests/redis_cluster.py), started the first time a test asks."""
    reason = cluster_unsupported()
    if reason is not None:
        pytest.skip(f"no local Redis Cluster: {reason}")
    cluster = LocalRedisCluster(tmp_path_factory.mktemp("redis-cluster"), masters=3)
    cluster.start()
    yield cluster
    cluster.stop()


@pytest.fixture
def redis_cluster_url(redis_cluster: LocalRedisCluster) -> str:
    """The test cluster, empty: a ``redis+cluster://`` URL (``open_redis`` answers a cluster client)."""
    redis_cluster.flush()
    return redis_cluster.url


@pytest.fixture(scope="session")
def auth_secret() -> str:
    return secrets.token_urlsafe(32)


@pytest.fixture(scope="session")
def tokens(auth_secret: str) -> dict[str, str]:
    return {
        "admin": issue_token(auth_secret, "root", ["admin"]),
        "evaluator": issue_token(auth_secret, "judge", ["evaluator"]),
        "participant": issue_token(auth_secret, "alice", ["participant"]),
        "participant2": issue_token(auth_secret, "bob", ["participant"]),
    }


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Benchmark cache shared by the whole run; IFR_TEST_DATA_DIR keeps it across runs."""
    kept = os.environ.get("IFR_TEST_DATA_DIR")
    if kept:
        Path(kept).mkdir(parents=True, exist_ok=True)
        return Path(kept)
    return tmp_path_factory.mktemp("benchmark")


@pytest.fixture
def service_env(redis_url: str, auth_secret: str, data_dir: Path, tmp_path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
    env.update(
        IFR_REDIS_URL=redis_url,
        IFR_AUTH_SECRET=auth_secret,
        IFR_DATA_DIR=str(data_dir),
        IFR_MODEL_STORE=str(tmp_path / "models"),
        # a fresh store here is a random init of the test's preset, whatever the repository ships
        # (tests/stack runs the stack as users do, shipped model included)
        IFR_MODEL_SHIPPED_DIR=str(tmp_path / "no-shipped-model"),
        IFR_LOG_LEVEL="INFO",
        PYTHONUNBUFFERED="1",
        OMP_NUM_THREADS="1",
        OMP_WAIT_POLICY="PASSIVE",
    )
    return env


@dataclass
class ServiceHandle:
    """A service running as a real process, started by the stack's own code."""

    name: str
    stack: LocalStack
    env: dict[str, str]
    label: str = ""
    pid: int = 0

    @property
    def url(self) -> str:
        return address(self.name, self.env).url

    @property
    def log_path(self) -> Path:
        return self.stack.log_path(self.label or self.name)

    def start(self, timeout: float = 60.0) -> None:
        self.pid = self.stack.start_service(self.name, self.env, label=self.label or None)
        wait_ready(self.url, timeout=timeout, pid=self.pid, log_path=self.log_path)

    def stop(self) -> None:
        if self.pid:
            stop(self.pid, expect=f"services.{self.name}")
            self.pid = 0

    def restart(self, timeout: float = 60.0) -> None:
        self.stop()
        self.start(timeout)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


@pytest.fixture
def start_service(service_env: dict[str, str], tmp_path: Path):  # noqa: ANN201 - a factory
    """``start_service("env", extra_env={...}, wait=True) -> ServiceHandle``. Services started in one
    test find each other: a later one gets the URL of the first of each name. Starting a name twice
    gives a second replica on its own port."""
    stack = LocalStack(tmp_path / "stack", base_env=service_env)
    started: list[ServiceHandle] = []
    urls: dict[str, str] = {}

    def factory(name: str, extra_env: dict[str, str] | None = None, wait: bool = True) -> ServiceHandle:
        env = {**service_env, **urls, f"{PREFIXES[name]}PORT": str(free_port()), **(extra_env or {})}
        replica = sum(h.name == name for h in started)
        handle = ServiceHandle(name, stack, env, label=f"{name}-{replica}")
        urls.setdefault(URL_VARS[name], handle.url)
        if wait:
            handle.start()
        else:
            handle.pid = stack.start_service(name, env, label=handle.label)
        started.append(handle)
        return handle

    yield factory
    for handle in reversed(started):
        handle.stop()
