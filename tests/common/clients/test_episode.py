"""The one episode client against a real env service: the budget as env grants it, failed steps that
never reach env, a resumed episode replayed for free, and the loop's three ways to end."""

from __future__ import annotations

import asyncio

import pytest

from services.common.clients.env import AsyncEnvClient, EnvClient
from services.common.clients.episode import (
    BudgetSpent,
    EpisodeSession,
    Failed,
    SyncEpisodeSession,
    play,
    play_sync,
)


@pytest.fixture
def env_url(start_service) -> str:  # noqa: ANN001
    return start_service("env").url


def _scene(env_url: str, token: str) -> tuple[str, int]:
    with EnvClient(env_url, token) as env:
        scene = next(iter(env.iter_scenes(split="train", room_type="bathroom")))
    return scene.scene_id, scene.num_objects


def test_play_spends_exactly_the_budget_and_counts_failed_steps(env_url: str, tokens) -> None:
    scene_id, n = _scene(env_url, tokens["evaluator"])

    async def run() -> tuple[str, EpisodeSession, list[int]]:
        async with AsyncEnvClient(env_url, tokens["evaluator"]) as env:
            session = await EpisodeSession.open(env, scene_id, budget=4)
            order = iter([Failed("not JSON"), 0, 1, Failed("unknown object"), 2, 3])
            seen: list[int] = []

            async def pick(_: EpisodeSession):  # noqa: ANN202
                return next(order)

            async def on_step(i: int, row: list[int]) -> None:
                seen.append(i)

            async with session:
                reason = await play(session, pick, on_step)
                with pytest.raises(BudgetSpent):
                    await session.interact(3)
                assert (await env.get_episode(session.episode_id)).budget_left == 2  # env saw two
            return reason, session, seen

    reason, session, seen = asyncio.run(run())
    assert n >= 4
    assert reason == "budget_spent" and session.truncated and session.budget_left == 0
    assert seen == [0, 1] and list(session.observed) == [0, 1] and session.steps == 4
    assert session.failed == [(0, "not JSON"), (3, "unknown object")]


def test_a_stop_and_all_touched_end_the_loop(env_url: str, tokens) -> None:
    scene_id, n = _scene(env_url, tokens["evaluator"])
    with EnvClient(env_url, tokens["evaluator"]) as env:
        with SyncEpisodeSession.open(env, scene_id, budget=1) as stopped:
            assert play_sync(stopped, lambda s: None) == "stopped" and stopped.budget_left == 1
        with SyncEpisodeSession.open(env, scene_id, budget_fraction=1.0) as every:
            left = iter(range(n))
            assert play_sync(every, lambda s: next(left)) == "all_touched"
            assert sorted(every.observed) == list(range(n)) and every.budget_left == 0


def test_a_resumed_episode_replays_its_history_for_free(env_url: str, tokens) -> None:
    scene_id, _ = _scene(env_url, tokens["evaluator"])

    async def run() -> None:
        async with AsyncEnvClient(env_url, tokens["evaluator"]) as env:
            first = await EpisodeSession.open(env, scene_id, budget=3)
            rows = {i: await first.interact(i) for i in (4, 2)}  # then the process "crashes"
            again = await EpisodeSession.attach(env, first.episode_id)
            assert again.earlier == [4, 2] and again.replaying and again.budget_left == 3
            assert await again.interact(4) == rows[4] and again.budget_left == 2  # free, still counted
            assert await again.interact(2) == rows[2] and not again.replaying and again.budget_left == 1
            await again.interact(5)
            assert again.truncated and again.end_reason() == "budget_spent"
            await again.close()

    asyncio.run(run())
