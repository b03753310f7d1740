"""Every way a policy server's answer can be wrong ends in the policy's outcome (a failed step, or the
submission's ``timeout`` / ``policy_error``), never in an exception the evaluation worker would take
for its own failure (``infra_error``, which gives the quota slot back). Real HTTP: a socket server on
loopback answers each request with the exact bytes under test."""

from __future__ import annotations

import asyncio
import contextlib
import gzip
import socket
import threading
import time
from collections.abc import Iterator

import pytest

from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyPrediction
from services.evaluator.addresses import AllowedAddresses
from services.evaluator.policy_client import (
    MAX_ANSWER_BYTES,
    Malformed,
    PolicyClient,
    PolicyTimeout,
    PolicyUnreachable,
)


def _http(body: bytes, *head: str, status: str = "200 OK", length: int | None = None) -> bytes:
    headers = [f"HTTP/1.1 {status}", f"content-length: {len(body) if length is None else length}", *head]
    return ("\r\n".join(headers) + "\r\n\r\n").encode() + body


JSON = "content-type: application/json"
ANSWERS: dict[str, tuple[bytes, type, str]] = {
    # encoding
    "not JSON": (_http(b"<html>", JSON), Malformed, "not JSON"),
    "invalid UTF-8": (_http(b'"\xff\xfe"', JSON), Malformed, "not JSON"),
    "a gzip body that is not gzip": (_http(b"hello", JSON, "content-encoding: gzip"), Malformed, "decoded"),
    "an unknown charset": (_http(b"{}", "content-type: application/json; charset=nope"), Malformed, "edges"),
    "nested 100k deep": (_http(b"[" * 100_000, JSON), Malformed, "not JSON"),
    "an integer of 5000 digits": (_http(b'{"edges": [[' + b"1" * 5000 + b", 0]]}", JSON), Malformed, "JSON"),
    # schema and values
    "a negative id": (_http(b'{"edges": [[-1, 0]]}', JSON), Malformed, "greater than or equal to 0"),
    "an edge of three": (_http(b'{"edges": [[0, 1, 2]]}', JSON), Malformed, "edges"),
    "an extra field": (_http(b'{"edges": [], "why": 1}', JSON), Malformed, "why"),
    # status
    "HTTP 500": (_http(b"{}", JSON, status="500 Internal Server Error"), Malformed, "HTTP 500"),
    "HTTP 999": (_http(b"{}", JSON, status="999 Odd"), Malformed, "HTTP 999"),
    "a redirect": (_http(b"", "location: http://10.0.0.1/", status="307 Temporary Redirect"), Malformed, "redirect"),
    # size
    "over the size limit": (
        _http(gzip.compress(b" " * (MAX_ANSWER_BYTES + 10)), JSON, "content-encoding: gzip"),
        Malformed,
        "larger than",
    ),
    # transport
    "a body shorter than its length": (_http(b"{}", JSON, length=50), PolicyUnreachable, "broke off"),
    "not HTTP at all": (b"SSH-2.0-OpenSSH_9.2\r\n", PolicyUnreachable, "broke off"),
    "a connection closed at once": (b"", PolicyUnreachable, "broke off"),
}


class RawServer:
    """Answers every connection with ``reply`` (after ``delay`` s), then closes it."""

    def __init__(self) -> None:
        self.reply, self.delay = b"", 0.0
        self.socket = socket.create_server(("127.0.0.1", 0))
        self.port = self.socket.getsockname()[1]
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.socket.accept()
            except OSError:
                return
            with conn:
                conn.recv(1 << 20)
                time.sleep(self.delay)
                with contextlib.suppress(OSError):
                    conn.sendall(self.reply)


@pytest.fixture(scope="module")
def raw() -> Iterator[RawServer]:
    server = RawServer()
    yield server
    server.socket.close()


def _predict(port: int, timeout: float = 2.0):  # noqa: ANN202 - the outcome, raised or returned
    async def call():  # noqa: ANN202
        target = await AllowedAddresses(["127.0.0.0/8"]).check(f"http://127.0.0.1:{port}")
        client = PolicyClient(target, timeout)
        try:
            return await client.predict(EpisodeEnd(episode_id="e", reason="stopped", interactions=0))
        finally:
            await client.aclose()

    try:
        return asyncio.run(call())
    except (PolicyTimeout, PolicyUnreachable) as exc:
        return exc


@pytest.mark.parametrize("name", list(ANSWERS))
def test_a_wrong_answer_is_the_policys_outcome(raw: RawServer, name: str) -> None:
    reply, outcome, reason = ANSWERS[name]
    raw.reply, raw.delay = reply, 0.0
    got = _predict(raw.port)
    assert isinstance(got, outcome), got
    assert reason in (got.reason if isinstance(got, Malformed) else str(got)), got


def test_an_answer_later_than_the_timeout_is_a_timeout(raw: RawServer) -> None:
    raw.reply, raw.delay = _http(b'{"edges": []}', JSON), 1.5
    assert isinstance(_predict(raw.port, timeout=0.5), PolicyTimeout)


def test_a_valid_answer_is_used(raw: RawServer) -> None:
    raw.reply, raw.delay = _http(b'{"edges": [[0, 1]]}', JSON), 0.0
    assert _predict(raw.port) == PolicyPrediction(edges=[[0, 1]])


def test_no_server_at_all_is_unreachable() -> None:
    with socket.create_server(("127.0.0.1", 0)) as closed:
        port = closed.getsockname()[1]
    got = _predict(port)
    assert isinstance(got, PolicyUnreachable) and "unreachable" in str(got)


def test_an_action_naming_a_negative_object_fails_the_protocol() -> None:
    assert PolicyAction.model_validate({"action": "act", "object_id": 0}).object_id == 0
    with pytest.raises(ValueError, match="greater than or equal to 0"):
        PolicyAction.model_validate({"action": "act", "object_id": -1})
