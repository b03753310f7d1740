"""Idle connections: the services' clients drop one before a server closes it. uvicorn closes a
connection idle for its keep-alive timeout; a client reusing it in that instant loses the request
(RemoteProtocolError). In CI, a readiness probe from the model to the env lost its request so, and the
orchestrator's /readyz answered 503 with every service up."""

from __future__ import annotations

import asyncio
import http.client
import threading
import time
from collections.abc import Iterator

import pytest
import uvicorn
from fastapi import FastAPI, Request

from services.common.http_client import CLIENT_KEEP_ALIVE_S, SERVER_KEEP_ALIVE_S, AsyncServiceClient, ServiceClient
from services.common.schemas.policy import PolicyObservation
from services.evaluator.addresses import Target
from services.evaluator.policy_client import PolicyClient
from services.stack.redis_server import free_port

IDLE_S = CLIENT_KEEP_ALIVE_S + 0.3  # longer than a client keeps an idle connection


@pytest.fixture(scope="module")
def port_echo() -> Iterator[str]:
    """A real uvicorn server, with the services' keep-alive, answering with the caller's port."""
    app = FastAPI()

    @app.get("/port")
    async def port(request: Request) -> dict[str, int]:
        return {"port": request.client.port}

    @app.post("/v1/act")
    async def act(request: Request) -> dict[str, object]:  # a policy: the port is the object it acts on
        return {"action": "act", "object_id": request.client.port}

    config = uvicorn.Config(app, port=free_port(), log_level="error", timeout_keep_alive=SERVER_KEEP_ALIVE_S)
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started:
        assert time.monotonic() < deadline, "the echo server did not start"
        time.sleep(0.02)
    yield f"http://127.0.0.1:{config.port}"
    server.should_exit = True
    thread.join(10)


def _ports_sync(url: str) -> tuple[int, int, int]:
    with ServiceClient(url) as client:
        first, again = client.request("GET", "/port")["port"], client.request("GET", "/port")["port"]
        time.sleep(IDLE_S)
        return first, again, client.request("GET", "/port")["port"]


def _ports_async(url: str) -> tuple[int, int, int]:
    async def scenario() -> tuple[int, int, int]:
        client = AsyncServiceClient(url)
        try:
            first, again = (
                (await client.request("GET", "/port"))["port"],
                (await client.request("GET", "/port"))["port"],
            )
            await asyncio.sleep(IDLE_S)
            return first, again, (await client.request("GET", "/port"))["port"]
        finally:
            await client.aclose()

    return asyncio.run(scenario())


def _ports_policy(url: str) -> tuple[int, int, int]:
    port = int(url.rsplit(":", 1)[1])
    target = Target(url=url, address="127.0.0.1", port=port, host_header=f"127.0.0.1:{port}", path="")
    observation = PolicyObservation(episode_id="e", step=1, num_objects=1, budget=1, budget_left=1)

    async def scenario() -> tuple[int, int, int]:
        client = PolicyClient(target, call_timeout_s=10)
        try:
            first, again = (await client.act(observation)).object_id, (await client.act(observation)).object_id
            await asyncio.sleep(IDLE_S)
            return first, again, (await client.act(observation)).object_id
        finally:
            await client.aclose()

    return asyncio.run(scenario())


@pytest.mark.parametrize("ports", [_ports_sync, _ports_async, _ports_policy], ids=["sync", "async", "policy"])
def test_a_client_reuses_a_busy_connection_and_drops_an_idle_one(port_echo, ports) -> None:  # noqa: ANN001
    first, again, after_idle = ports(port_echo)
    assert first == again  # back to back: one connection, kept alive
    assert after_idle != first  # idle past the client's expiry: a new connection, not the server's to close


def test_a_service_keeps_an_idle_connection_open_longer_than_a_client_does(start_service) -> None:  # noqa: ANN001
    """On the real env process (``serve``): one connection, two requests with the clients' idle time between."""
    env = start_service("env")
    host, port = env.url.removeprefix("http://").split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=5)  # reads whole answers, keeps the socket
    try:
        answers, local_ports = [], []
        for pause in (0, IDLE_S):
            time.sleep(pause)
            conn.request("GET", "/healthz")  # a socket the server had closed: RemoteDisconnected here
            response = conn.getresponse()
            answers.append((response.status, response.read()))
            local_ports.append(conn.sock.getsockname()[1])
    finally:
        conn.close()
    assert [status for status, _ in answers] == [200, 200]
    assert local_ports[0] == local_ports[1]  # still the first connection: the client drops it first
