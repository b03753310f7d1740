"""Server errors found by fuzzing the landed stack, each now a 4xx/503 in the error shape:
on a tiny app built by the same factory as the three services."""

from __future__ import annotations

import json

import pytest
from fastapi import APIRouter, Request
from fastapi.testclient import TestClient
from pydantic import BaseModel

from services.common.app import create_service_app
from services.common.auth import ParticipantDep
from services.common.codec import BINARY_MEDIA_TYPE, CodecError, unpack, wire_to_array
from services.common.negotiation import parse_body
from services.common.settings import ServiceSettings


class Note(BaseModel):
    text: str


router = APIRouter(prefix="/v1")


@router.post("/notes")
async def create_note(note: Note) -> dict:
    return {"text": note.text}


@router.post("/parsed")
async def parsed(request: Request) -> dict:
    return {"text": (await parse_body(request, Note)).text}


@router.get("/notes/{note_id}")
async def get_note(note_id: str, _: ParticipantDep, request: Request) -> dict:
    return {"value": await request.app.state.redis.get(f"note:{note_id}")}


@router.delete("/notes/{note_id}")
async def delete_note(note_id: str) -> dict:
    return {}


@pytest.fixture
def client(redis_url: str, auth_secret: str):
    settings = ServiceSettings(redis_url=redis_url, auth_secret=auth_secret, max_body_bytes=1000)
    app = create_service_app(service="test", version="0", settings=settings, description="t", routers=[router])
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def _code(response) -> str:
    return response.json()["error"]["code"]


def test_a_non_ascii_byte_in_a_token_is_401(client: TestClient) -> None:
    answer = client.get("/v1/notes/1", headers={"authorization": "Bearer ifr1.a.\xe9".encode("latin-1")})
    assert answer.status_code == 401 and _code(answer) == "invalid_token"


@pytest.mark.parametrize(
    "array",
    [
        {"datatype": "INT32", "shape": [1], "data": [1099511627776]},
        {"datatype": "INT64", "shape": [1], "data": [2**70]},
        {"datatype": "UINT8", "shape": [1], "data": [-1]},
        {"datatype": "FP32", "shape": [1], "data": [10**400]},
        {"datatype": "FP32", "shape": [1], "data": [1e300]},
        {"datatype": {}, "shape": [1], "data": [1]},
        {"datatype": "FP32", "shape": [1], "data": ["1"]},
        {"datatype": "FP32", "shape": [1], "data": [True]},
        {"datatype": "INT32", "shape": [1], "data": [1.5]},
        {"datatype": "BOOL", "shape": [1], "data": [1]},
        {"datatype": "FP32", "shape": [1], "data": [[1.0]]},
        {"datatype": "FP32", "shape": [True], "data": [1.0]},
    ],
)
def test_values_a_datatype_cannot_hold_are_refused(array: dict) -> None:
    with pytest.raises(CodecError):
        wire_to_array(json.loads(json.dumps(array)))


def test_values_a_datatype_holds_still_decode() -> None:
    assert wire_to_array({"datatype": "FP32", "shape": [2], "data": [1, 2.5]}).tolist() == [1.0, 2.5]
    assert wire_to_array({"datatype": "INT64", "shape": [1], "data": [2**62]}).tolist() == [2**62]
    assert wire_to_array({"datatype": "UINT8", "shape": [2], "data": [0, 255]}).tolist() == [0, 255]


def test_json_nested_5000_deep_is_a_4xx(client: TestClient) -> None:
    deep = '{"text": ' + "[" * 5000 + "]" * 5000 + "}"
    for path in ("/v1/notes", "/v1/parsed"):
        answer = client.post(path, content=deep, headers={"content-type": "application/json"})
        assert 400 <= answer.status_code < 500, (path, answer.status_code)
        assert "error" in answer.json()


def test_binary_metadata_nested_900_deep_is_a_codec_error() -> None:
    from safetensors.numpy import save

    payload = save({}, metadata={"ifr.json": '{"text": ' + "[" * 900 + "]" * 900 + "}"})
    with pytest.raises(CodecError, match="nested too deeply"):
        unpack(payload)


def test_binary_metadata_nested_deep_on_a_route_is_422(auth_secret: str, redis_url: str) -> None:
    from safetensors.numpy import save

    settings = ServiceSettings(redis_url=redis_url, auth_secret=auth_secret)
    app = create_service_app(service="test", version="0", settings=settings, description="t", routers=[router])
    payload = save({}, metadata={"ifr.json": '{"text": ' + "[" * 900 + "]" * 900 + "}"})
    with TestClient(app, raise_server_exceptions=False) as client:
        answer = client.post("/v1/parsed", content=payload, headers={"content-type": BINARY_MEDIA_TYPE})
    assert answer.status_code == 422 and "nested too deeply" in answer.text


def test_a_chunked_body_over_the_limit_is_413(client: TestClient) -> None:
    def chunks():
        yield b'{"text": "'
        for _ in range(20):
            yield b"x" * 100
        yield b'"}'

    for path in ("/v1/notes", "/v1/parsed"):
        answer = client.post(path, content=chunks(), headers={"content-type": "application/json"})
        assert answer.status_code == 413 and _code(answer) == "payload_too_large", (path, answer.text)


def test_405_names_every_allowed_method(client: TestClient) -> None:
    answer = client.put("/v1/notes/1")
    assert answer.status_code == 405 and _code(answer) == "method_not_allowed"
    assert set(answer.headers["allow"].split(", ")) == {"GET", "DELETE"}
    assert client.post("/healthz").headers["allow"] == "GET"


def test_a_redis_outage_is_503_with_retry_after(client: TestClient, redis_server, tokens) -> None:
    headers = {"authorization": f"Bearer {tokens['participant']}"}
    assert client.get("/v1/notes/1", headers=headers).status_code == 200
    redis_server.stop()
    try:
        answer = client.get("/v1/notes/1", headers=headers)
        assert answer.status_code == 503 and _code(answer) == "redis_unavailable"
        assert int(answer.headers["retry-after"]) > 0
        ready = client.get("/readyz")
        assert ready.status_code == 503 and int(ready.headers["retry-after"]) > 0
    finally:
        redis_server.start()
    assert client.get("/v1/notes/1", headers=headers).status_code == 200


def test_a_revoked_token_is_refused(client: TestClient, tokens, monkeypatch: pytest.MonkeyPatch) -> None:
    import asyncio

    from services.common.auth import REVOKED, RevokedTokens, issue_token, token_id
    from services.common.redis_client import open_redis

    monkeypatch.setattr(REVOKED, "refresh_s", 0.0)  # services re-read the list every 2 s
    secret = client.app.state.auth_secret
    doomed, kept = issue_token(secret, "mallory", ["participant"]), issue_token(secret, "alice", ["participant"])
    assert client.get("/v1/notes/1", headers={"authorization": f"Bearer {doomed}"}).status_code == 200

    async def revoke() -> None:
        redis = open_redis(client.app.state.settings.redis_url.get_secret_value())
        await RevokedTokens.revoke(redis, token_id(doomed) or "")
        await redis.aclose()

    asyncio.run(revoke())
    answer = client.get("/v1/notes/1", headers={"authorization": f"Bearer {doomed}"})
    assert answer.status_code == 401 and _code(answer) == "token_revoked"
    assert client.get("/v1/notes/1", headers={"authorization": f"Bearer {kept}"}).status_code == 200


def test_in_flight_limit_refuses_the_request_over_it() -> None:
    import asyncio

    from services.common.limits import InFlightLimit, TooManyRequests

    async def scenario() -> None:
        limit = InFlightLimit(1)
        async with limit.hold("alice"):
            with pytest.raises(TooManyRequests) as refused:
                async with limit.hold("alice"):
                    pass
            assert refused.value.headers["Retry-After"] == "1"
            async with limit.hold("bob"):
                pass
        async with limit.hold("alice"):  # released when the first request ended
            pass

    asyncio.run(scenario())


def test_docs_need_no_cdn(client: TestClient) -> None:
    page = client.get("/docs")
    assert page.status_code == 200
    assert "http://" not in page.text and "https://" not in page.text  # every asset from this service
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css"):
        assert f"/docs/assets/{asset}" in page.text
        served = client.get(f"/docs/assets/{asset}")
        assert served.status_code == 200 and len(served.content) > 10_000


def _count(route: str, status: str) -> float:
    from services.common.metrics import REQUESTS

    return REQUESTS.labels("test", "POST", route, status)._value.get()


def test_a_client_gone_mid_body_is_499_not_a_server_error(redis_url: str, auth_secret: str) -> None:
    """A robot that drops its connection half-way through a cloud upload is not the server failing."""
    import socket
    import threading
    import time

    import uvicorn

    from services.stack.redis_server import free_port

    settings = ServiceSettings(redis_url=redis_url, auth_secret=auth_secret, max_body_bytes=100_000)
    app = create_service_app(service="test", version="0", settings=settings, description="t", routers=[router])
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 20
        while not server.started and time.monotonic() < deadline:
            time.sleep(0.05)
        before = _count("/v1/parsed", "500"), _count("/v1/parsed", "499")
        with socket.create_connection(("127.0.0.1", port)) as conn:
            conn.sendall(
                b"POST /v1/parsed HTTP/1.1\r\nhost: x\r\ncontent-type: application/json\r\n"
                b"content-length: 5000\r\n\r\n" + b'{"text": "' + b"a" * 100
            )
            time.sleep(0.2)  # the route is reading the body when the client goes
        while _count("/v1/parsed", "499") == before[1] and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _count("/v1/parsed", "499") == before[1] + 1
        assert _count("/v1/parsed", "500") == before[0]
    finally:
        server.should_exit = True
        thread.join(10)
