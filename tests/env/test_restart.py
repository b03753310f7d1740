"""Episode state lives in Redis: SIGKILLing the service process and starting it again loses nothing.
Played through the typed clients (sync before the restart, asyncio after), as a remote agent would."""

from __future__ import annotations

import asyncio
import os
import signal
import time

from services.common.clients.env import AsyncEnvClient, EnvClient
from services.common.schemas.episodes import EpisodeHistory, InteractionResult
from services.stack.processes import alive


async def _continue(
    url: str, token: str, episode_id: str
) -> tuple[InteractionResult, InteractionResult, EpisodeHistory]:
    client = AsyncEnvClient(url, token)
    try:
        again = await client.interact(episode_id, 0)
        second = await client.interact(episode_id, 1)
        return again, second, await client.get_episode(episode_id)
    finally:
        await client.aclose()


def test_an_episode_survives_a_restart_of_the_service(start_service, tokens: dict, scene_id: str) -> None:
    service = start_service("env")
    with EnvClient(service.url, tokens["participant"]) as client:
        episode = client.create_episode(scene_id, budget=3)
        first = client.interact(episode.episode_id, 0)
    assert first.budget_left == 2

    old_pid = service.pid
    os.kill(old_pid, signal.SIGKILL)  # no graceful shutdown: nothing gets a chance to be saved
    deadline = time.monotonic() + 10
    while alive(old_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    service.start()
    assert service.pid != old_pid  # a new process, with nothing of the old one's memory

    again, second, history = asyncio.run(_continue(service.url, tokens["participant"], episode.episode_id))
    assert again.repeated and again.changed == first.changed and again.budget_left == 2
    assert (second.step, second.budget_left, second.repeated) == (1, 1, False)
    assert [i.object_id for i in history.interactions] == [0, 1]
    assert history.owner == "alice" and history.status == "open"


def test_an_episode_survives_a_restart_of_redis(api, auth: dict, scene_id: str, redis_server) -> None:
    headers = auth["participant"]
    episode_id = api.post("/v1/episodes", json={"scene_id": scene_id, "budget": 3}, headers=headers).json()[
        "episode_id"
    ]
    act = f"/v1/episodes/{episode_id}/interactions"
    assert api.post(act, json={"object_id": 0}, headers=headers).status_code == 200

    redis_server.stop()  # SIGTERM: redis-server finishes its AOF; its script cache is gone after the start
    redis_server.start()

    resumed = api.post(act, json={"object_id": 1}, headers=headers)
    assert resumed.status_code == 200, resumed.text
    assert (resumed.json()["step"], resumed.json()["budget_left"]) == (1, 1)
