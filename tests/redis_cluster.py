"""A small Redis Cluster on loopback for the tests: N masters, no replicas, each a ``RedisServer`` of
the stack's own code with the cluster options, joined by ``redis-cli --cluster create``. Every wait is
bounded; ``stop()`` ends every node it started."""

from __future__ import annotations

import os
import re
import secrets
import shutil
import subprocess
import time
from pathlib import Path

import redis as redis_sync

from services.stack.redis_server import RedisServer, free_port

MIN_VERSION = (7, 0)  # ``cluster-port``: the bus port is chosen free too, not data port + 10000


def cluster_unsupported() -> str | None:
    """Why this machine cannot run the cluster tests, or None when it can."""
    server, cli = shutil.which("redis-server"), shutil.which("redis-cli")
    if server is None:
        return "redis-server is not installed"
    if cli is None:
        return "redis-cli is not installed (it creates the cluster)"
    banner = subprocess.run([server, "--version"], capture_output=True, text=True, timeout=10).stdout
    found = re.search(r"v=(\d+)\.(\d+)", banner)
    if found is None or (int(found[1]), int(found[2])) < MIN_VERSION:
        wanted = ".".join(map(str, MIN_VERSION))
        return f"needs redis-server >= {wanted} for cluster mode here, found {banner.strip()!r}"
    return None


def _free_ports(n: int) -> list[int]:
    ports: list[int] = []
    while len(ports) < n:
        port = free_port()
        if port not in ports:
            ports.append(port)
    return ports


class LocalRedisCluster:
    def __init__(self, directory: Path, masters: int = 3) -> None:
        self.password = secrets.token_urlsafe(16)
        ports = _free_ports(2 * masters)
        self.nodes = [
            RedisServer(
                directory / f"node-{k}",
                ports[k],
                self.password,
                extra_args=[
                    "--cluster-enabled",
                    "yes",
                    "--cluster-config-file",
                    "nodes.conf",
                    "--cluster-port",
                    str(ports[masters + k]),
                    "--cluster-node-timeout",
                    "5000",
                    "--appendonly",
                    "no",  # the last of a repeated option wins: no AOF to write
                ],
            )
            for k in range(masters)
        ]

    @property
    def url(self) -> str:
        """What ``open_redis`` takes: one node; the client finds the others."""
        return f"redis+cluster://:{self.password}@127.0.0.1:{self.nodes[0].port}"

    def start(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        try:
            for node in self.nodes:
                node.start(timeout=max(1.0, deadline - time.monotonic()))
            create = [
                "redis-cli",
                "--cluster",
                "create",
                *(f"127.0.0.1:{node.port}" for node in self.nodes),
                "--cluster-replicas",
                "0",
                "--cluster-yes",
            ]
            made = subprocess.run(
                create,
                env={**os.environ, "REDISCLI_AUTH": self.password},
                capture_output=True,
                text=True,
                timeout=max(1.0, deadline - time.monotonic()),
            )
            if made.returncode != 0:
                raise RuntimeError(f"redis-cli --cluster create failed:\n{made.stdout}\n{made.stderr}")
            self._wait_formed(deadline)
        except BaseException:
            self.stop()
            raise

    def _wait_formed(self, deadline: float) -> None:
        """Every node sees every slot served and every other node: the state a client can route by."""
        while True:
            infos = [self._info(node) for node in self.nodes]
            if all(
                info.get("cluster_state") == "ok"
                and info.get("cluster_slots_ok") == "16384"
                and info.get("cluster_known_nodes") == str(len(self.nodes))
                for info in infos
            ):
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"the cluster did not form in time: {infos}")
            time.sleep(0.05)

    def _info(self, node: RedisServer) -> dict[str, str]:
        client = redis_sync.Redis(host="127.0.0.1", port=node.port, password=self.password, socket_timeout=2)
        try:
            info = client.cluster("INFO")  # parsed by redis-py: field -> value
        finally:
            client.close()
        return {str(k): str(v) for k, v in info.items()}

    def flush(self) -> None:
        """Every master emptied (a test's fresh start)."""
        for node in self.nodes:
            client = redis_sync.Redis(host="127.0.0.1", port=node.port, password=self.password, socket_timeout=2)
            try:
                client.flushall()
            finally:
                client.close()

    def stop(self) -> None:
        for node in self.nodes:
            node.stop()
