"""One training scene played through the real env and model services: a crash between an env
interaction and its replay write loses nothing and duplicates nothing when the scene is played again,
and the replayed scene makes the same decisions; each record's reward is the paper's on its belief row."""

from __future__ import annotations

import asyncio

import numpy as np
import torch

from services.common.clients.env import AsyncEnvClient
from services.common.clients.model import AsyncModelClient
from services.common.redis_client import open_redis
from services.common.replay import read_replay
from services.common.reward import exploration_reward
from services.orchestrator.policy.actor_critic import STOP, ActorCritic, PolicyConfig
from services.orchestrator.rollout import RolloutContext, SceneTrajectory, play_scene
from tests.orchestrator.conftest import TINY_SERVED


def test_a_crash_before_the_replay_write_is_repaired_once(start_service, tokens, redis_url) -> None:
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
        policy = ActorCritic(PolicyConfig())
        ctx = RolloutContext(
            env=env,
            model=model,
            redis=redis,
            replay_stream="crash-test",
            run_id="r",
            loop=0,
            seed=7,
            policy=policy,
            policy_version="p0",
            model_version=version,
            random_action_prob=0.0,
        )
        episode = await env.create_episode(scene.scene_id, budget=5)
        # the "crash": the env granted an interaction whose replay record was never written
        await env.interact(episode.episode_id, 3)
        first = await play_scene(ctx, scene.scene_id, 0, episode.episode_id)
        records = await read_replay(redis, "crash-test")
        spent = episode.budget - (await env.get_episode(episode.episode_id)).budget_left
        assert first.transitions[0].action == 3  # the env's history comes first
        assert len(records) == spent == first.interactions  # one record per granted interaction
        assert len({r.record_id for r in records}) == len(records)
        for record in records:
            assert record.belief_before is not None and record.reward is not None
            assert record.reward == exploration_reward(np.array(record.belief_before), record.row())
        # played again after a crash at its very end: same decisions, no new record, no budget spent
        again = await play_scene(ctx, scene.scene_id, 0, episode.episode_id)
        assert [t.action for t in again.transitions] == [t.action for t in first.transitions]
        assert len(await read_replay(redis, "crash-test")) == len(records)
        assert (await env.get_episode(episode.episode_id)).budget_left == episode.budget - spent
        # the trajectory survives its safetensors round trip
        back = SceneTrajectory.from_bytes(first.to_bytes())
        assert [t.action for t in back.transitions] == [t.action for t in first.transitions]
        assert back.transitions[-1].done and (back.transitions[-1].action == STOP or back.interactions == 5)
        np.testing.assert_array_equal(back.features, first.features)
        await asyncio.gather(env.aclose(), model.aclose())
        await redis.aclose()

    asyncio.run(run())
