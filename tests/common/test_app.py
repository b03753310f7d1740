"""The factory's promises, checked on a tiny app: error shape, request ids, readiness, metrics, limits."""

import logging

import pytest
from fastapi import APIRouter
from fastapi.testclient import TestClient
from pydantic import BaseModel, Field

from services.common.app import create_service_app
from services.common.auth import ParticipantDep
from services.common.settings import ServiceSettings


class Order(BaseModel):
    count: int = Field(ge=1)
    label: str


router = APIRouter(prefix="/v1")


@router.post("/orders")
async def create_order(order: Order) -> dict:
    return {"count": order.count}


@router.get("/boom")
async def boom() -> dict:
    raise RuntimeError("kaboom")


@router.get("/mine")
async def mine(who: ParticipantDep) -> dict:
    return {"subject": who.subject}


@pytest.fixture
def client(redis_url: str, auth_secret: str):
    settings = ServiceSettings(redis_url=redis_url, auth_secret=auth_secret, max_body_bytes=1000)
    app = create_service_app(service="test", version="0", settings=settings, description="t", routers=[router])
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def _is_error_shape(response, code: str) -> dict:
    body = response.json()
    assert set(body) == {"error"}
    assert body["error"]["code"] == code
    assert body["error"]["request_id"] == response.headers["x-request-id"]
    return body["error"]


def test_unknown_route_is_a_json_404_with_request_id(client: TestClient) -> None:
    r = client.get("/v1/nowhere")
    assert r.status_code == 404 and r.headers["content-type"].startswith("application/json")
    _is_error_shape(r, "not_found")


def test_invalid_body_names_the_field(client: TestClient) -> None:
    r = client.post("/v1/orders", json={"count": 0, "label": "x"})
    assert r.status_code == 422
    err = _is_error_shape(r, "validation_error")
    assert [d["field"] for d in err["details"]] == ["count"]
    assert "count" in err["message"]


def test_a_raising_handler_is_a_json_500_logged_with_the_request_id(
    client: TestClient, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.ERROR):
        r = client.get("/v1/boom", headers={"x-request-id": "trace-42"})
    assert r.status_code == 500 and "<html" not in r.text.lower()
    assert _is_error_shape(r, "internal_error")["request_id"] == "trace-42"
    logged = [rec for rec in caplog.records if "kaboom" in rec.getMessage() or "kaboom" in str(rec.exc_info)]
    assert logged and all(getattr(rec, "request_id", None) == "trace-42" for rec in logged)


def test_oversized_body_is_413(client: TestClient) -> None:
    r = client.post("/v1/orders", content=b"{" + b" " * 2000 + b"}", headers={"content-type": "application/json"})
    assert r.status_code == 413
    _is_error_shape(r, "payload_too_large")


def test_tokens_are_required_and_checked(client: TestClient, tokens: dict[str, str]) -> None:
    assert client.get("/v1/mine").status_code == 401
    assert client.get("/v1/mine", headers={"authorization": "Bearer junk"}).status_code == 401
    ok = client.get("/v1/mine", headers={"authorization": f"Bearer {tokens['participant']}"})
    assert ok.json() == {"subject": "alice"}


def test_health_ready_metrics_and_docs(client: TestClient) -> None:
    assert client.get("/healthz").json()["status"] == "alive"
    ready = client.get("/readyz")
    assert ready.status_code == 200 and ready.json()["checks"] == {"redis": "ok"}
    client.get("/v1/nowhere")
    client.post("/v1/orders", json={"count": 2, "label": "x"})
    metrics = client.get("/metrics").text
    assert 'route="/v1/orders",service="test",status="200"' in metrics
    assert 'ifr_http_requests_total{method="GET",route="unmatched",service="test",status="404"}' in metrics
    assert client.get("/openapi.json").json()["info"]["title"].startswith("IFR-Explore")
    assert client.get("/docs").status_code == 200


def test_readiness_is_503_while_redis_is_down(client: TestClient, redis_server) -> None:
    redis_server.stop()
    try:
        r = client.get("/readyz")
        assert r.status_code == 503
        err = _is_error_shape(r, "not_ready")
        assert err["details"][0]["field"] == "redis"
    finally:
        redis_server.start()
    assert client.get("/readyz").status_code == 200
