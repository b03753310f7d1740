"""Pieces of a run's steps that a user reads off its status and its replay, on a real Redis: the one
name of the exploring policy, and the loop's trajectories handed to PPO in the order they were played
(GAE runs along them)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np

from services.common.redis_client import open_redis
from services.common.schemas.runs import RunRequest
from services.orchestrator.loop import ExploreTrainRun, RunDeps
from services.orchestrator.rollout import SceneTrajectory, Transition
from services.orchestrator.runs import RunStore, SceneProgress


async def _run(redis_url: str, tmp_path: Path, **request: object) -> tuple[ExploreTrainRun, RunStore]:
    store = RunStore(open_redis(redis_url))
    status, _ = await store.create(RunRequest(**request), owner="t")  # type: ignore[arg-type]
    deps = RunDeps(store=store, env=None, model=None, admin=None, policy_dir=tmp_path)  # type: ignore[arg-type]
    return ExploreTrainRun(deps, status), store


def test_the_exploring_policy_has_one_name(redis_url: str, tmp_path: Path) -> None:
    ppo, _ = asyncio.run(_run(redis_url, tmp_path / "a", run_id="named-ppo"))
    random, _ = asyncio.run(_run(redis_url, tmp_path / "b", run_id="named-random", policy="random"))
    assert ppo.policy_version == "p0" and random.policy_version == "random"  # once "random" and "p0" at once
    ppo.status.loop = 3
    assert ppo.policy_version == "p3"


def test_trajectories_come_in_play_order_not_by_scene_id(redis_url: str, tmp_path: Path) -> None:
    train = [(f"scene-{k:02d}", 4) for k in range(12)]

    def trajectory(scene_id: str) -> bytes:
        t = Transition(np.zeros((4, 4), np.float32), np.zeros(4, bool), 1, -0.5, 0.1, 1.0, True)
        return SceneTrajectory(scene_id, "e", None, [t]).to_bytes()

    async def commit_and_read() -> tuple[list[str], list[str]]:
        run, store = await _run(redis_url, tmp_path, run_id="ordered", seed=5)
        run.scene_cache = (train, [])
        played = [train[i][0] for i in run._play_order(len(train))]
        for scene_id in sorted(played):  # committed in any order
            await store.commit_scene("ordered", 0, scene_id, SceneProgress("e", True, 1), trajectory(scene_id))
        return played, [t.scene_id for t in await run._trajectories()]

    played, handed = asyncio.run(commit_and_read())
    assert played != sorted(played)  # the test means something only when the orders differ
    assert handed == played
