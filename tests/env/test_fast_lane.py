"""The interaction's fast lane answers as the FastAPI route does, and leaves to the route every
request the route would refuse (in process, real Redis)."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from services.common.auth import REVOKED, RevokedTokens, issue_token, token_id
from services.common.redis_client import open_redis
from services.env.api import fast_lane

ROUTE_ONLY = "application/json; charset=utf-8"  # a JSON body the lane leaves to the route


@pytest.fixture
def lane_answers(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The status of every answer the lane gave itself (the requests it left to the route are not here)."""
    answered: list[int] = []
    serve = fast_lane._serve

    async def spy(*args: Any) -> Any:
        response = await serve(*args)
        if response is not None:
            answered.append(response.status_code)
        return response

    monkeypatch.setattr(fast_lane, "_serve", spy)
    return answered


def _open(api: TestClient, headers: dict, scene_id: str, budget: int) -> str:
    answer = api.post("/v1/episodes", json={"scene_id": scene_id, "budget": budget}, headers=headers)
    assert answer.status_code == 201, answer.text
    return answer.json()["episode_id"]


def _act(api: TestClient, headers: dict, episode_id: str, body: bytes, content_type: str) -> httpx.Response:
    return api.post(
        f"/v1/episodes/{episode_id}/interactions",
        content=body,
        headers={**headers, "content-type": content_type},
    )


def _comparable(answer: httpx.Response, episode_id: str) -> tuple[int, Any]:
    """Status and body with the ids that differ between two episodes (episode, request) blanked."""
    text = answer.text.replace(episode_id, "<episode>")
    body = httpx.Response(200, content=text).json()
    if "error" in body:
        body["error"]["request_id"] = "<request>"
    return answer.status_code, body


def test_the_lane_answers_every_outcome_as_the_route_does(
    api: TestClient, auth: dict, scene_id: str, lane_answers: list[int]
) -> None:
    headers = auth["participant"]
    by_lane, by_route = _open(api, headers, scene_id, 3), _open(api, headers, scene_id, 3)
    plays = [0, 1, 0, 2, 3]  # new, new, a free repeat, new (budget spent), over the budget
    for object_id in plays:
        body = b'{"object_id":%d}' % object_id
        lane = _act(api, headers, by_lane, body, "application/json")
        route = _act(api, headers, by_route, body, ROUTE_ONLY)
        assert _comparable(lane, by_lane) == _comparable(route, by_route), object_id
        assert lane.headers["content-type"] == route.headers["content-type"]
        assert lane.headers["x-request-id"]
    assert lane_answers == [200, 200, 200, 200, 409]  # the lane did answer its episode's five
    assert lane.json()["error"]["code"] == "budget_exhausted"

    api.delete(f"/v1/episodes/{by_lane}", headers=headers)
    closed = _act(api, headers, by_lane, b'{"object_id":1}', "application/json")
    assert closed.status_code == 409 and closed.json()["error"]["code"] == "episode_closed"
    history = api.get(f"/v1/episodes/{by_lane}", headers=headers).json()
    assert [i["object_id"] for i in history["interactions"]] == [0, 1, 2]

    metrics = api.get("/metrics").text  # both ways are counted under the route's template
    assert 'route="/v1/episodes/{episode_id}/interactions"' in metrics


@pytest.mark.parametrize(
    ("body", "code"),
    [
        (b'{"object_id":true}', "validation_error"),  # strict: a bool is not an int
        (b'{"object_id":"1"}', "validation_error"),
        (b'{"object_id":1.0}', "validation_error"),
        (b'{"object_id":1,"extra":2}', "validation_error"),
        (b'{"object_id":-1}', "validation_error"),
        (b'{"object_id":100000}', "unknown_object"),
        (b"[1]", "validation_error"),
        (b'{"object_id":', "validation_error"),
    ],
)
def test_what_the_route_would_refuse_is_refused_by_the_route(
    api: TestClient, auth: dict, scene_id: str, lane_answers: list[int], body: bytes, code: str
) -> None:
    headers = auth["participant"]
    episode_id = _open(api, headers, scene_id, 2)
    assert _act(api, headers, episode_id, b'{"object_id":0}', "application/json").status_code == 200
    refused = _act(api, headers, episode_id, body, "application/json")
    assert refused.status_code == 422 and refused.json()["error"]["code"] == code, refused.text
    assert lane_answers == [200]  # the refusal came from the route, which had the whole body to read
    again = _act(api, headers, episode_id, b'{"object_id":1}', "application/json")
    assert again.status_code == 200 and again.json()["budget_left"] == 0


def test_tokens_and_owners_are_checked_on_the_lane(
    api: TestClient, auth: dict, auth_secret: str, scene_id: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    episode_id = _open(api, auth["participant"], scene_id, 3)
    act = lambda headers: _act(api, headers, episode_id, b'{"object_id":0}', "application/json")  # noqa: E731
    assert act(auth["participant2"]).json()["error"]["code"] == "episode_not_found"  # not bob's
    assert act({}).json()["error"]["code"] == "missing_token"
    assert act({"authorization": "Bearer ifr1.x.y"}).json()["error"]["code"] == "invalid_token"
    expired = issue_token(auth_secret, "alice", ["participant"], ttl_seconds=-1)
    assert act({"authorization": f"Bearer {expired}"}).json()["error"]["code"] == "token_expired"

    doomed = issue_token(auth_secret, "alice", ["participant"])
    assert act({"authorization": f"Bearer {doomed}"}).status_code == 200
    monkeypatch.setattr(REVOKED, "refresh_s", 0.0)  # services re-read the list every 2 s

    async def revoke() -> None:
        redis = open_redis(api.app.state.settings.redis_url.get_secret_value())  # type: ignore[attr-defined]
        await RevokedTokens.revoke(redis, token_id(doomed) or "")
        await redis.aclose()

    asyncio.run(revoke())
    assert act({"authorization": f"Bearer {doomed}"}).json()["error"]["code"] == "token_revoked"
    assert act(auth["evaluator"]).json()["repeated"] is True  # evaluators reach every episode


def test_a_redis_outage_on_the_lane_is_503_with_retry_after(
    api: TestClient, auth: dict, scene_id: str, redis_server: Any, lane_answers: list[int]
) -> None:
    headers = auth["participant"]
    episode_id = _open(api, headers, scene_id, 3)
    assert _act(api, headers, episode_id, b'{"object_id":0}', "application/json").status_code == 200
    redis_server.stop()
    try:
        down = _act(api, headers, episode_id, b'{"object_id":1}', "application/json")
        assert down.status_code == 503 and down.json()["error"]["code"] == "redis_unavailable"
        assert int(down.headers["retry-after"]) > 0
    finally:
        redis_server.start()
    assert _act(api, headers, episode_id, b'{"object_id":1}', "application/json").status_code == 200
    assert lane_answers == [200, 503, 200]
