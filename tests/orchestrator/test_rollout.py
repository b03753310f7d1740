"""One training scene played through the real env and model services: env writes one replay record per
granted interaction (tagged with the run), a scene played again after a crash replays its history for
free, makes the same decisions and adds no record, and each transition's reward is the paper's on the
belief row its decision was made on."""

from __future__ import annotations

import asyncio

import numpy as np
import torch

from services.common.clients.env import AsyncEnvClient
from services.common.clients.model import AsyncModelClient
from services.common.redis_client import open_redis
from services.common.replay import ReplayTags, read_replay
from services.common.reward import exploration_reward
from services.orchestrator.policy.actor_critic import STOP, ActorCritic, PolicyConfig
from services.orchestrator.rollout import RolloutContext, SceneTrajectory, play_scene
from tests.orchestrator.conftest import TINY_SERVED


def test_a_scene_played_again_after_a_crash_repeats_itself_and_writes_no_record_twice(
    start_service, tokens, redis_url
) -> None:
    env_service = start_service("env")
    model_service = start_service("model", extra_env=TINY_SERVED)
    token = tokens["evaluator"]

    async def run() -> None:
        redis = open_redis(redis_url)
        env, model = AsyncEnvClient(env_service.url, token), AsyncModelClient(model_service.url, token)
        page = await env.list_scenes(split="train", room_type="bathroom", limit=1)
        scene = page.items[0]
        version = (await model.prior(scene_id=scene.scene_id)).model_version
        torch.manual_seed(0)
        ctx = RolloutContext(
            env=env,
            model=model,
            loop=0,
            seed=7,
            policy=ActorCritic(PolicyConfig()),
            model_version=version,
            random_action_prob=0.0,
        )
        tags = ReplayTags(run_id="r", loop=0, model_version=version, policy_version="p0")
        episode = await env.create_episode(scene.scene_id, budget=5, replay_stream="crash-test", replay_tags=tags)
        await env.interact(episode.episode_id, 3)  # granted before a "crash" of the rollout
        first = await play_scene(ctx, scene.scene_id, 0, episode.episode_id)
        records = await read_replay(redis, "crash-test")
        spent = episode.budget - (await env.get_episode(episode.episode_id)).budget_left
        assert first.transitions[0].action == 3  # the env's history comes first
        assert len(records) == spent == first.interactions  # one record per granted interaction
        assert len({r.record_id for r in records}) == len(records)
        assert all(ReplayTags.model_validate(r.model_dump()) == tags for r in records)
        rows = {r.object_id: r.row() for r in records}
        for t in first.transitions:
            if t.action != STOP:
                assert t.reward == exploration_reward(t.belief[t.action], rows[t.action])
        # played again after a crash at its very end: same decisions, no new record, no budget spent
        again = await play_scene(ctx, scene.scene_id, 0, episode.episode_id)
        assert [t.action for t in again.transitions] == [t.action for t in first.transitions]
        assert len(await read_replay(redis, "crash-test")) == len(records)
        assert (await env.get_episode(episode.episode_id)).budget_left == episode.budget - spent
        # the trajectory survives its round trip through the system's binary encoding
        back = SceneTrajectory.from_bytes(first.to_bytes())
        assert [(t.action, t.reward) for t in back.transitions] == [(t.action, t.reward) for t in first.transitions]
        assert back.transitions[-1].done and (back.transitions[-1].action == STOP or back.interactions == 5)
        np.testing.assert_array_equal(back.features, first.features)
        np.testing.assert_array_equal(back.transitions[1].touched, first.transitions[1].touched)
        await asyncio.gather(env.aclose(), model.aclose())
        await redis.aclose()

    asyncio.run(run())
