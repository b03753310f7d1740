"""/v1/replay/{name}: a replay stream's records a page at a time, in stream order, for evaluators only
(in process on the test Redis); the typed clients follow the pages (a real env process); /readyz names
the benchmark served."""

from __future__ import annotations

import asyncio
import uuid

import httpx
import pytest
from fastapi.testclient import TestClient

from services.common.clients.env import AsyncEnvClient, EnvClient
from services.common.replay import ReplayRecord
from services.common.schemas.benchmark import BenchmarkInfo
from services.common.schemas.replay import REPLAY_PAGE_MAX, ReplayPage
from services.env.benchmark.store import BENCHMARK_VERSION
from tests.env._replay import replay_records


def _stream() -> str:
    return f"pages-{uuid.uuid4().hex[:12]}"  # the test Redis is shared by the session: a fresh stream


def _record(api: TestClient, auth: dict, scene_id: str, stream: str, objects: list[int]) -> str:
    """One episode on ``scene_id`` naming ``stream`` that acts on ``objects`` in order; its id."""
    created = api.post(
        "/v1/episodes",
        json={"scene_id": scene_id, "budget": len(objects), "replay_stream": stream},
        headers=auth["evaluator"],
    )
    assert created.status_code == 201, created.text
    episode_id = created.json()["episode_id"]
    for object_id in objects:
        acted = api.post(
            f"/v1/episodes/{episode_id}/interactions", json={"object_id": object_id}, headers=auth["evaluator"]
        )
        assert acted.status_code == 200, acted.text
    return episode_id


def _page(api: TestClient, headers: dict, name: str, **params: object) -> httpx.Response:
    return api.get(f"/v1/replay/{name}", params=params, headers=headers)


def _pages(api: TestClient, headers: dict, name: str, limit: int) -> list[ReplayPage]:
    pages: list[ReplayPage] = []
    token: str | None = None
    while True:
        params: dict[str, object] = {"limit": limit} | ({"page_token": token} if token else {})
        answer = _page(api, headers, name, **params)
        assert answer.status_code == 200, answer.text
        pages.append(ReplayPage.model_validate(answer.json()))
        token = pages[-1].next_page_token
        if token is None:
            return pages


def _error(answer: httpx.Response) -> tuple[int, str, list[str]]:
    error = answer.json()["error"]
    return answer.status_code, error["code"], [d["field"] for d in error["details"]]


def test_records_come_back_in_stream_order_across_pages(
    api: TestClient, auth: dict, small_scene_ids: list[str], redis_url: str
) -> None:
    stream = _stream()
    first = _record(api, auth, small_scene_ids[0], stream, [3, 0, 2])
    second = _record(api, auth, small_scene_ids[1], stream, [1, 4])
    stored = replay_records(redis_url, stream)  # what env wrote, in stream order
    assert [(r.episode_id, r.object_id) for r in stored] == [
        (first, 3),
        (first, 0),
        (first, 2),
        (second, 1),
        (second, 4),
    ]

    pages = _pages(api, auth["evaluator"], stream, limit=2)
    assert [len(p.items) for p in pages] == [2, 2, 1]
    assert [r for p in pages for r in p.items] == stored
    assert [r.step for r in pages[0].items + pages[1].items] == [0, 1, 2, 0]
    # a page that ends the stream exactly says so: no empty page after it
    assert [len(p.items) for p in _pages(api, auth["admin"], stream, limit=5)] == [5]
    assert [len(p.items) for p in _pages(api, auth["evaluator"], stream, limit=4)] == [4, 1]
    # the default page holds them all
    whole = _page(api, auth["evaluator"], stream)
    assert whole.status_code == 200 and ReplayPage.model_validate(whole.json()).items == stored

    # a stream still being written: what is appended after a page comes on the next one
    token = pages[1].next_page_token
    third = _record(api, auth, small_scene_ids[2], stream, [0])
    rest = ReplayPage.model_validate(_page(api, auth["evaluator"], stream, limit=2, page_token=token).json())
    assert [(r.episode_id, r.object_id) for r in rest.items] == [(second, 4), (third, 0)]
    assert rest.next_page_token is None


def test_only_evaluators_and_admins_read_replay(api: TestClient, auth: dict, scene_id: str) -> None:
    stream = _stream()
    _record(api, auth, scene_id, stream, [0])
    assert _error(_page(api, auth["participant"], stream)) == (403, "insufficient_scope", [])
    assert api.get(f"/v1/replay/{stream}").status_code == 401
    assert _page(api, auth["admin"], stream).status_code == 200


def test_a_token_the_pages_never_gave_is_422(api: TestClient, auth: dict, scene_id: str) -> None:
    stream, other = _stream(), _stream()
    _record(api, auth, scene_id, stream, [0, 1, 2])
    _record(api, auth, scene_id, other, [0, 1])
    given = ReplayPage.model_validate(_page(api, auth["evaluator"], stream, limit=1).json()).next_page_token
    assert given is not None
    foreign = ReplayPage.model_validate(_page(api, auth["evaluator"], other, limit=1).json()).next_page_token
    made_up = [
        "abc",
        "12",
        "1-2-3",
        "-1-0",
        "1-1\n",
        "99999999999999999999-0",  # above a uint64: no entry id Redis could have given
        "18446744073709551615-18446744073709551615",  # the largest id: well-formed, not in the stream
        "1-1",  # well-formed, not in the stream
        foreign,  # another stream's
        "",
    ]
    for token in made_up:
        answer = _page(api, auth["evaluator"], stream, page_token=token)
        assert _error(answer) == (422, "validation_error", ["page_token"]), (token, answer.text)
    assert _page(api, auth["evaluator"], stream, page_token=given).status_code == 200


def test_an_unknown_stream_is_404_and_a_bad_name_or_limit_422(api: TestClient, auth: dict, scene_id: str) -> None:
    assert _error(_page(api, auth["evaluator"], _stream())) == (404, "replay_not_found", ["name"])
    assert _error(_page(api, auth["evaluator"], _stream(), page_token="1-0")) == (404, "replay_not_found", ["name"])
    assert _page(api, auth["evaluator"], "Bad%20Name").status_code == 422
    stream = _stream()
    _record(api, auth, scene_id, stream, [0])
    for limit in (0, -1, REPLAY_PAGE_MAX + 1, "ten"):
        assert _page(api, auth["evaluator"], stream, limit=limit).status_code == 422, limit
    assert _page(api, auth["evaluator"], stream, limit=REPLAY_PAGE_MAX).status_code == 200


def test_readiness_names_the_benchmark_served(api: TestClient, env_settings) -> None:  # noqa: ANN001
    answer = api.get("/readyz")
    assert answer.status_code == 200, answer.text
    info = BenchmarkInfo.model_validate(answer.json()["info"])
    assert (info.benchmark_version, info.benchmark_seed) == (BENCHMARK_VERSION, env_settings.benchmark_seed)


@pytest.fixture
def env_url(start_service) -> str:  # noqa: ANN001
    return start_service("env").url


def test_both_clients_follow_the_pages_and_name_the_benchmark(
    env_url: str, tokens: dict[str, str], small_scene_ids: list[str], redis_url: str
) -> None:
    stream = _stream()
    with EnvClient(env_url, tokens["evaluator"]) as env:
        for scene_id in small_scene_ids[:2]:
            episode = env.create_episode(scene_id, budget=3, replay_stream=stream)
            for object_id in (2, 0, 1):
                env.interact(episode.episode_id, object_id)
        stored = replay_records(redis_url, stream)
        assert len(stored) == 6
        assert list(env.iter_replay(stream, limit=4)) == stored
        assert list(env.iter_replay(stream)) == stored
        assert env.replay(stream, limit=4).next_page_token is not None
        assert env.benchmark().benchmark_version == BENCHMARK_VERSION

    async def read() -> tuple[list[ReplayRecord], BenchmarkInfo]:
        async with AsyncEnvClient(env_url, tokens["evaluator"]) as env:
            return [r async for r in env.iter_replay(stream, limit=5)], await env.benchmark()

    records, info = asyncio.run(read())
    assert records == stored and info.benchmark_version == BENCHMARK_VERSION
