"""The run queue told honestly, through a real orchestrator process and Redis: a run that waits for a
worker is PENDING with how many runs are ahead of it (across a restart too), the worker drives
``IFR_ORCH_RUN_CONCURRENCY`` runs at once, ``ifr run list --active`` lists the queue, and ``ifr run stop``
stops several runs at once.

The runs are held in the queue, not trained: the orchestrator's env and model services are a stub that
is ready but answers every call 503, so a started run stays RUNNING at BASELINE (retrying, as it does
through an outage) until it is stopped."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from typer.testing import CliRunner

from services.cli.main import app as cli
from services.cli.run import follow
from services.common.clients.orchestrator import OrchestratorClient
from services.common.schemas.runs import RunRequest, RunStatus

HELD = dict(room_types=["bathroom"], loops=1, interactions_per_loop=10, validation_scenes=1)


class _Unavailable(BaseHTTPRequestHandler):
    """Ready (so the orchestrator is), and 503 to every call a run makes."""

    def _answer(self) -> None:
        ready = self.path == "/readyz"
        body = {"status": "ready"} if ready else {"error": {"code": "unavailable", "message": "held by the test"}}
        raw = json.dumps(body).encode()
        self.send_response(200 if ready else 503)
        self.send_header("content-type", "application/json")
        self.send_header("content-length", str(len(raw)))
        self.end_headers()
        self.wfile.write(raw)

    do_GET = do_POST = do_PUT = do_PATCH = do_DELETE = _answer

    def log_message(self, *_: object) -> None:
        pass


@pytest.fixture
def unavailable() -> Iterator[str]:
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Unavailable)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.fixture
def concurrency() -> int:
    return 1


@pytest.fixture
def orch(start_service, tmp_path: Path, unavailable: str, concurrency: int):  # noqa: ANN201 - a ServiceHandle
    return start_service(
        "orchestrator",
        extra_env={
            "IFR_ORCH_ENV_URL": unavailable,
            "IFR_ORCH_MODEL_URL": unavailable,
            "IFR_ORCH_POLICY_STORE": str(tmp_path / "policies"),
            "IFR_ORCH_RUN_LEASE_S": "2",
            "IFR_ORCH_RUN_POLL_S": "0.2",
            "IFR_ORCH_RUN_CONCURRENCY": str(concurrency),
        },
    )


@pytest.fixture
def client(orch, tokens: dict[str, str]) -> Iterator[OrchestratorClient]:
    with OrchestratorClient(orch.url, tokens["evaluator"]) as c:
        yield c


@pytest.fixture
def ifr(orch, auth_secret: str, tmp_path: Path) -> Callable[..., tuple[int, str]]:
    """``ifr ARGS...`` against this orchestrator -> (exit code, output)."""
    env = {"IFR_AUTH_SECRET": auth_secret, "IFR_ORCH_URL": orch.url, "IFR_VAR_DIR": str(tmp_path / "var")}

    def invoke(*args: str) -> tuple[int, str]:
        result = CliRunner().invoke(cli, list(args), env=env)
        return result.exit_code, result.output

    return invoke


def wait_for(
    client: OrchestratorClient, run_id: str, until: Callable[[RunStatus], bool], timeout: float = 30.0
) -> RunStatus:
    deadline = time.monotonic() + timeout
    while not until(status := client.run(run_id)):
        assert time.monotonic() < deadline, f"run {run_id} still {status}\n{client.run_logs(run_id).logs}"
        time.sleep(0.1)
    return status


def driven(status: RunStatus) -> bool:
    return status.status == "RUNNING" and status.queue_position is None


def stopped(status: RunStatus) -> bool:
    return status.status == "STOPPED"


def start(client: OrchestratorClient, run_id: str) -> RunStatus:
    return client.start_run(RunRequest(run_id=run_id, **HELD))  # type: ignore[arg-type]


def test_a_run_behind_a_running_one_says_it_is_queued_and_starts_when_that_one_ends(client, capsys) -> None:
    start(client, "m-first")
    wait_for(client, "m-first", driven)
    second = start(client, "z-second")
    assert (second.status, second.queue_position) == ("PENDING", 1)
    assert (start(client, "a-third").status, client.run("a-third").queue_position) == ("PENDING", 2)
    assert client.run("z-second").queue_position == 1 and client.run("m-first").queue_position is None

    followed: list[RunStatus] = []
    watcher = threading.Thread(target=lambda: followed.append(follow(client, "z-second", poll_s=0.1)))
    watcher.start()
    client.stop_run("m-first")
    wait_for(client, "m-first", stopped)
    wait_for(client, "z-second", driven)  # the next in the queue (by creation), not the later one
    assert (client.run("a-third").status, client.run("a-third").queue_position) == ("PENDING", 1)
    client.stop_run("z-second")
    watcher.join(timeout=30)
    assert followed and followed[0].status == "STOPPED"
    said = capsys.readouterr().out
    assert "run z-second: queued, 1 ahead" in said and "run z-second: started" in said
    assert said.index("queued, 1 ahead") < said.index("started")
    wait_for(client, "a-third", driven)


def test_a_queued_run_stays_queued_with_its_place_across_a_restart(orch, client) -> None:
    start(client, "z-ahead")
    wait_for(client, "z-ahead", driven)
    start(client, "a-behind")
    orch.restart()
    wait_for(client, "z-ahead", driven)
    assert "resumed at BASELINE" in client.run_logs("z-ahead").logs
    behind = client.run("a-behind")
    assert (behind.status, behind.queue_position) == ("PENDING", 1)


@pytest.mark.parametrize("concurrency", [2])
def test_with_concurrency_2_two_runs_run_at_once(client) -> None:
    for run_id in ("one", "two", "three"):
        start(client, run_id)
    wait_for(client, "one", driven)
    wait_for(client, "two", driven)
    third = client.run("three")
    assert (third.status, third.queue_position) == ("PENDING", 2)
    client.stop_run("one")
    wait_for(client, "three", driven)
    assert driven(client.run("two"))


def test_list_active_shows_exactly_the_queued_and_running_runs(client, ifr) -> None:
    for run_id in ("done-early", "running", "queued", "dropped"):
        start(client, run_id)
    wait_for(client, "done-early", driven)
    client.stop_run("done-early")
    wait_for(client, "running", driven)
    client.stop_run("dropped")  # stopped while queued
    active = client.runs(active=True).items
    assert [(r.run_id, r.status, r.queue_position) for r in active] == [
        ("running", "RUNNING", None),
        ("queued", "PENDING", 1),
    ]
    assert {r.run_id for r in client.runs().items} == {"done-early", "running", "queued", "dropped"}
    code, out = ifr("run", "list", "--active")
    assert code == 0, out
    lines = out.splitlines()
    assert [line.split()[0] for line in lines] == ["running", "queued"]
    assert "queued, 1 ahead" in lines[1] and "queued" not in lines[0]
    code, out = ifr("run", "status", "queued")
    assert code == 0 and "PENDING (queued, 1 ahead)" in out, out


def test_stop_stops_several_runs_at_once_and_all_active(client, ifr) -> None:
    for run_id in ("a", "b", "c", "d"):
        start(client, run_id)
    wait_for(client, "a", driven)
    code, out = ifr("run", "stop", "a", "c", "no-such-run")
    assert code == 1, out  # one could not be stopped; the others are
    assert "no-such-run" in out
    wait_for(client, "a", stopped)
    assert stopped(client.run("c"))
    wait_for(client, "b", driven)
    assert client.run("d").queue_position == 1
    code, out = ifr("run", "stop", "--all-active")
    assert code == 0, out
    for run_id in ("b", "d"):
        wait_for(client, run_id, stopped)
    assert client.runs(active=True).items == []
