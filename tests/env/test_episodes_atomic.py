"""The budget check and the spending are one atomic step in Redis: 50 concurrent interaction requests
on a budget-5 episode, sent over real HTTP to two real service processes, grant exactly 5."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx

from tests.env._replay import replay_records

BUDGET = 5
REQUESTS = 50


async def _storm(urls: list[str], headers: dict[str, str], episode_id: str, num_objects: int) -> list[httpx.Response]:
    """REQUESTS interactions at once, on distinct objects where the scene has enough, split over replicas."""
    limits = httpx.Limits(max_connections=REQUESTS)
    clients = [httpx.AsyncClient(base_url=url, headers=headers, limits=limits, timeout=30) for url in urls]
    try:
        calls = [
            clients[k % len(clients)].post(
                f"/v1/episodes/{episode_id}/interactions", json={"object_id": k % num_objects}
            )
            for k in range(REQUESTS)
        ]
        return list(await asyncio.gather(*calls))
    finally:
        await asyncio.gather(*(c.aclose() for c in clients))


def _create(url: str, headers: dict[str, str], body: dict[str, Any]) -> dict[str, Any]:
    response = httpx.post(f"{url}/v1/episodes", json=body, headers=headers)
    assert response.status_code == 201, response.text
    return response.json()


def test_fifty_concurrent_interactions_grant_exactly_the_budget(
    start_service,
    auth: dict,
    scene_id: str,
    redis_url: str,
) -> None:
    replicas = [start_service("env"), start_service("env")]
    urls = [r.url for r in replicas]
    headers = auth["evaluator"]
    episode = _create(urls[0], headers, {"scene_id": scene_id, "budget": BUDGET, "replay_stream": "storm"})
    n = episode["num_objects"]
    assert n > BUDGET, "the test needs more objects than the budget"

    responses = asyncio.run(_storm(urls, headers, episode["episode_id"], n))

    assert {r.status_code for r in responses} <= {200, 409}
    granted = [r.json() for r in responses if r.status_code == 200 and not r.json()["repeated"]]
    assert len(granted) == BUDGET
    assert sorted(g["step"] for g in granted) == list(range(BUDGET))
    assert all(r.json()["error"]["code"] == "budget_exhausted" for r in responses if r.status_code == 409)
    history = httpx.get(f"{urls[1]}/v1/episodes/{episode['episode_id']}", headers=headers).json()
    assert history["budget_left"] == 0 and len(history["interactions"]) == BUDGET
    # the replay stream got one record per granted interaction, no more, no fewer
    records = replay_records(redis_url, "storm")
    assert sorted((r.step, r.object_id) for r in records) == sorted((g["step"], g["object_id"]) for g in granted)
