"""A private redis-server: loopback only, a password, AOF persistence in its own directory."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from services.stack.processes import alive, spawn, stop

INSTALL_HINT = "redis-server is not installed: run 'sudo apt-get install redis-server' (Debian/Ubuntu)"


def find_redis_server(install: bool = True) -> str:
    """The redis-server binary; installs Debian's package when missing and we are root."""
    path = shutil.which("redis-server")
    if path:
        return path
    if install and os.geteuid() == 0 and shutil.which("apt-get"):
        print("redis-server missing: installing Debian's package (apt-get install redis-server)...")
        subprocess.run(["apt-get", "update", "-qq"], check=False)
        subprocess.run(
            ["apt-get", "install", "-y", "-qq", "redis-server"],
            check=False,
            env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"},
        )
        path = shutil.which("redis-server")
        if path:
            return path
    raise RuntimeError(INSTALL_HINT)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class RedisServer:
    """One redis-server process. ``stop()`` then ``start()`` keeps the port, password and data, so a
    test can take Redis away and bring it back."""

    def __init__(
        self,
        directory: Path,
        port: int,
        password: str,
        pid_path: Path | None = None,
        extra_args: Sequence[str] = (),
    ) -> None:
        self.directory = directory
        self.port = port
        self.password = password
        self.pid_path = pid_path
        self.extra_args = tuple(extra_args)  # more redis-server options (a cluster node's, in the tests)
        self.pid: int | None = None

    @property
    def url(self) -> str:
        return f"redis://:{self.password}@127.0.0.1:{self.port}/0"

    def start(self, timeout: float = 10.0) -> None:
        self.directory.mkdir(parents=True, exist_ok=True, mode=0o700)
        self.directory.chmod(0o700)  # the AOF holds every episode and token revocation
        argv = [
            find_redis_server(),
            "--port",
            str(self.port),
            "--bind",
            "127.0.0.1",
            "--protected-mode",
            "yes",
            "--requirepass",
            self.password,
            "--appendonly",
            "yes",
            "--appendfsync",
            "everysec",
            "--dir",
            str(self.directory),
            "--save",
            "",
            "--daemonize",
            "no",
            *self.extra_args,
        ]
        self.pid = spawn(argv, env=os.environ, log_path=self.directory / "redis.log", pid_path=self.pid_path)
        self._wait(timeout)

    def _wait(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            assert self.pid is not None
            if not alive(self.pid):
                log = (self.directory / "redis.log").read_text(errors="replace")[-2000:]
                raise RuntimeError(f"redis-server exited at start:\n{log}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5) as conn:
                    conn.sendall(f"AUTH {self.password}\r\nPING\r\n".encode())
                    answer = b""
                    while b"\n" not in answer.partition(b"\n")[2]:  # two replies: +OK, +PONG
                        chunk = conn.recv(64)
                        if not chunk:
                            break
                        answer += chunk
                    if b"PONG" in answer:
                        return
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError(f"redis-server on port {self.port} did not answer within {timeout} s")

    def stop(self) -> None:
        if self.pid is not None:
            stop(self.pid, expect="redis-server")
            self.pid = None
        if self.pid_path is not None:
            self.pid_path.unlink(missing_ok=True)
