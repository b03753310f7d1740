"""The model service and the env service it reads scenes from: a flaky env is retried with backoff,
an env that is down is a 503 with Retry-After (a dependency failure, never a 500 or the client's 4xx)."""

from __future__ import annotations

import asyncio
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from services.common.errors import ApiError
from services.model.scene_source import ENV_ATTEMPTS, EnvScenes
from tests.model._api_data import bearer


class FlakyEnv(BaseHTTPRequestHandler):
    """A real HTTP server: 503 for the first ``failures`` requests, then the env's 404 error shape."""

    failures = 0
    seen: list[str] = []

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        FlakyEnv.seen.append(self.path)
        failing = len(FlakyEnv.seen) <= FlakyEnv.failures
        status = 503 if failing else 404
        body = {"error": {"code": "not_ready" if failing else "scene_not_found", "message": "m", "request_id": "r"}}
        payload = json.dumps(body).encode()
        self.send_response(status)
        self.send_header("content-type", "application/json")
        self.send_header("content-length", str(len(payload)))
        self.end_headers()
        self.wfile.write(payload)

    def log_message(self, *_: object) -> None:
        pass


@pytest.fixture
def flaky_env():
    server = ThreadingHTTPServer(("127.0.0.1", 0), FlakyEnv)
    FlakyEnv.seen = []
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server
    server.shutdown()
    server.server_close()


def _fetch(url: str, scene_id: str = "kitchen-test-0000"):
    async def run():
        scenes = EnvScenes(url, "s" * 32)
        try:
            return await scenes.fetch(scene_id)
        finally:
            await scenes.aclose()

    return asyncio.run(run())


def test_transient_env_failures_are_retried(flaky_env) -> None:
    FlakyEnv.failures = ENV_ATTEMPTS - 1
    with pytest.raises(ApiError) as answer:
        _fetch(f"http://127.0.0.1:{flaky_env.server_port}")
    assert answer.value.status == 404 and answer.value.code == "scene_not_found"
    assert len(FlakyEnv.seen) == ENV_ATTEMPTS and FlakyEnv.seen[0] == "/v1/scenes/kitchen-test-0000"


def test_an_env_that_stays_down_is_503_with_retry_after(flaky_env) -> None:
    FlakyEnv.failures = 100
    with pytest.raises(ApiError) as answer:
        _fetch(f"http://127.0.0.1:{flaky_env.server_port}")
    assert answer.value.status == 503 and answer.value.headers == {"Retry-After": "5"}
    assert len(FlakyEnv.seen) == ENV_ATTEMPTS


def test_unreachable_env_is_503_on_the_route(client, tokens) -> None:
    # the client fixture's env_url names a port nothing listens on
    answer = client.post("/v1/priors", json={"scene_id": "kitchen-test-0000"}, headers=bearer(tokens["participant"]))
    assert answer.status_code == 503 and answer.json()["error"]["code"] == "env_unavailable"
    assert int(answer.headers["retry-after"]) > 0
