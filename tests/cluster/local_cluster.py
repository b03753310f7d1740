"""A local Ray cluster of two nodes on loopback for the tests: the same keeper process `ifr cluster up`
starts (services/stack/ray_cluster.py), one per test session, stopped at the end."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from services.common.ray_runtime import ADDRESS_ENV, loopback_environment
from services.stack.ray_cluster import read_state

START_TIMEOUT_S = 180.0


def ray_or_skip() -> None:
    os.environ.update(loopback_environment())  # before ray is imported: it reads them once
    try:
        import ray  # noqa: F401
        import ray.train.torch  # noqa: F401
    except ImportError:
        pytest.skip("ray[train] is not installed (pip install -e '.[dev]' installs it)")


def start_cluster(state_dir: Path, nodes: int = 2) -> Iterator[str]:
    """Yield the address of a fresh local cluster of ``nodes`` nodes; shut it down afterwards."""
    ray_or_skip()
    log = open(state_dir / "cluster.log", "wb")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen(
        [sys.executable, "-m", "services.stack.ray_cluster", "--nodes", str(nodes), "--state-dir", str(state_dir)],
        env={**os.environ, **loopback_environment()},
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while (state := read_state(state_dir)) is None:
            assert proc.poll() is None, (state_dir / "cluster.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "the local Ray cluster did not come up"
            time.sleep(0.2)
        previous = os.environ.get(ADDRESS_ENV)
        os.environ[ADDRESS_ENV] = state["address"]
        yield state["address"]
    finally:
        import ray

        if ray.is_initialized():
            ray.shutdown()
        os.environ.pop(ADDRESS_ENV, None)
        if "previous" in locals() and previous is not None:
            os.environ[ADDRESS_ENV] = previous
        proc.terminate()
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()
