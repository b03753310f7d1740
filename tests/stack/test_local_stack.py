"""`make up` for real: Redis and the four services as processes, the same code the Makefile runs."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import pytest
from typer.testing import CliRunner

from services.cli.main import app as cli
from services.stack.local import PREFIXES, SERVICES, LocalStack
from services.stack.processes import alive, group_alive
from services.stack.redis_server import free_port

REDIS_AWAY_S = 12.0


@pytest.fixture
def stack_env(tmp_path: Path, data_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
    env.update({f"{PREFIXES[n]}PORT": str(free_port()) for n in SERVICES})
    env.update(
        IFR_REDIS_PORT=str(free_port()),
        IFR_DATA_DIR=str(data_dir),
        OMP_NUM_THREADS="1",
        IFR_VAR_DIR=str(tmp_path / "var"),
    )
    return env


@pytest.fixture
def stack(tmp_path: Path, stack_env: dict[str, str]):
    s = LocalStack(tmp_path / "var", base_env=stack_env)
    yield s
    s.down()


def _cli(env: dict[str, str], *args: str):
    return CliRunner().invoke(cli, list(args), env=env)


def _wait_state(env: dict[str, str], run_id: str, until: Callable[[str], bool], timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while not until(state := json.loads(_cli(env, "run", "status", run_id, "--json").output)["status"]):
        assert time.monotonic() < deadline, f"run {run_id} still {state} after {timeout} s"
        time.sleep(0.5)
    return state


def test_up_brings_everything_to_ready_and_down_leaves_nothing(stack: LocalStack, stack_env) -> None:
    urls = stack.up(timeout=90)
    assert set(urls) == set(SERVICES) == {"env", "model", "orchestrator", "evaluator"}
    for url in urls.values():
        assert httpx.get(f"{url}/readyz", timeout=5).status_code == 200
    pids = stack.running()
    assert set(pids) == {*SERVICES, "redis"}
    assert all(group_alive(pid) for pid in pids.values())

    ok = _cli(stack_env, "status")
    assert ok.exit_code == 0, ok.output
    assert ok.output.count("ready") >= len(SERVICES) and "NOT" not in ok.output
    assert "evaluator" in ok.output
    # the CLI finds the evaluator of the stack: remote evaluation's commands go to it
    board = _cli(stack_env, "leaderboard", "--json")
    assert board.exit_code == 0, board.output
    assert json.loads(board.output)["phase"] == "dev"

    # the main job: test scenes played like a robot would, scored, and drawn; then a (short) live run
    picture_dir = stack.root / "demo"
    played = _cli(stack_env, "demo", "--out", str(picture_dir), "--live-interactions", "40", "--test-scenes", "2")
    assert played.exit_code == 0, played.output
    touches = [line for line in played.output.splitlines() if line.strip().startswith("touch")]
    assert touches and "stopped:" in played.output
    # the first test scene of each room type (fixed, not chosen), then the means beside the random init's
    assert played.output.count("\nscene ") == 4 and "served models: mean of 4" in played.output
    assert "random init init-" in played.output
    assert "before (random init)" in played.output and "after the live run" in played.output
    assert list(picture_dir.glob("*.png"))

    # Redis goes away mid-run: every service reports 503 with the reason, then recovers when it is
    # back, and the run in flight waits the outage out instead of failing
    one_loop = ["--loops", "1", "--interactions", "400", "--epochs", "1"]
    started = _cli(stack_env, "run", "start", *one_loop, "--run-id", "through-redis", "--no-wait")
    assert started.exit_code == 0, started.output
    assert _wait_state(stack_env, "through-redis", lambda s: s != "PENDING") == "RUNNING"
    redis = stack.redis()
    redis.pid = pids["redis"]
    redis.stop()
    for url in urls.values():
        r = httpx.get(f"{url}/readyz", timeout=10)
        assert r.status_code == 503 and "redis" in r.json()["error"]["message"]
    time.sleep(REDIS_AWAY_S)  # longer than redis-py's own retries of a command
    redis.start()
    for url in urls.values():
        assert httpx.get(f"{url}/readyz", timeout=10).status_code == 200

    def went_on(state: str) -> bool:
        logs = _cli(stack_env, "run", "logs", "through-redis").output
        assert state != "FAILED", logs
        return state == "SUCCEEDED" or "resumed" in logs or "retrying" in logs

    _wait_state(stack_env, "through-redis", went_on, timeout=120)
    assert _cli(stack_env, "run", "stop", "through-redis").exit_code == 0
    ended = _wait_state(stack_env, "through-redis", lambda s: s not in {"PENDING", "RUNNING"})
    assert ended in {"STOPPED", "SUCCEEDED"}

    assert set(stack.down()) == {*SERVICES, "redis"}
    assert not any(alive(pid) for pid in pids.values())
    assert not any(group_alive(pid) for pid in pids.values()), "a child of a service outlived `down`"
    assert stack.running() == {}


def test_status_against_a_stopped_stack_says_so_and_fails(stack_env) -> None:
    result = _cli(stack_env, "status")
    assert result.exit_code == 1
    assert "DOWN" in result.output and "make up" in result.output


def test_a_taken_port_is_named_with_its_variable_and_nothing_is_started(stack: LocalStack, stack_env) -> None:
    import socket

    with socket.socket() as squatter:
        squatter.bind(("127.0.0.1", int(stack_env["IFR_MODEL_PORT"])))
        squatter.listen()
        result = _cli(stack_env, "up", "--timeout", "30")
    assert result.exit_code == 1
    assert f"port {stack_env['IFR_MODEL_PORT']} (IFR_MODEL_PORT)" in result.output
    assert stack.running() == {}
