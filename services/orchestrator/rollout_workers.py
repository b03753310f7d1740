"""EXPLORE on Ray actors: a run's ``rollout_workers`` > 1, the orchestrator on a cluster (IFR_RAY_ADDRESS).

Each actor is a rollout worker in RLlib's sense (an EnvRunner): it holds the loop's policy and plays the
scenes it is handed through ``rollout.play_scene``, calling env and model over HTTP like the in-process
path (so env/model must be reachable from every node at the URLs the orchestrator uses). The
orchestrator keeps the loop's bookkeeping: it opens each scene's env episode with the scene's share of
the budget, commits a finished scene's trajectory, and hands out the next scene; ``rollout_workers``
scenes are in flight at once, placed across nodes (SPREAD).

Exactly once: env writes a replay record per granted interaction, atomically with the budget, so a
scene played again (a lost actor, a crash of the orchestrator) replays its episode's history as forced
actions (env answers a repeated object with its first row and spends nothing) and writes no record
twice. A scene whose actor died is handed to a fresh actor.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

from services.common.clients.env import AsyncEnvClient
from services.common.clients.model import AsyncModelClient
from services.orchestrator.rollout import RolloutContext, SceneTrajectory, play_scene

ACTOR_RESTARTS = 3  # a scene is handed to a fresh actor this often before the loop gives up


class RolloutActor:
    """The actor's body (made remote by ``RolloutPool``, so importing this module never needs Ray)."""

    def __init__(self, env: tuple[str, str | None], model: tuple[str, str | None], context: dict[str, Any]) -> None:
        self.ctx = RolloutContext(env=AsyncEnvClient(*env), model=AsyncModelClient(*model), **context)

    async def play(self, scene_id: str, scene_index: int, episode_id: str) -> tuple[bytes, str]:
        import ray

        trajectory = await play_scene(self.ctx, scene_id, scene_index, episode_id)
        return trajectory.to_bytes(), ray.get_runtime_context().get_node_id()


@dataclass
class Played:
    scene_id: str
    trajectory: SceneTrajectory
    node_id: str


class RolloutPool:
    """``workers`` rollout actors of one loop's policy; ``close()`` frees their CPUs for training."""

    def __init__(
        self, ray: Any, workers: int, env: AsyncEnvClient, model: AsyncModelClient, ctx: RolloutContext
    ) -> None:
        self.ray = ray
        self.remote = ray.remote(num_cpus=1, max_restarts=0)(RolloutActor).options(scheduling_strategy="SPREAD")
        self.args = (
            (env.base_url, env.token),
            (model.base_url, model.token),
            {
                "loop": ctx.loop,
                "seed": ctx.seed,
                "policy": ctx.policy,
                "model_version": ctx.model_version,
                "random_action_prob": ctx.random_action_prob,
            },
        )
        self.actors = [self.remote.remote(*self.args) for _ in range(workers)]
        self.replaced = 0  # actors that died and were replaced

    async def play(self, worker: int, scene_id: str, scene_index: int, episode_id: str) -> Played:
        """Play on actor ``worker``; an actor that dies is replaced and the scene played again."""
        for attempt in range(ACTOR_RESTARTS + 1):
            try:
                blob, node = await self.actors[worker].play.remote(scene_id, scene_index, episode_id)
                return Played(scene_id, SceneTrajectory.from_bytes(blob), node)
            except self.ray.exceptions.RayActorError:
                if attempt == ACTOR_RESTARTS:
                    raise
                self.actors[worker] = self.remote.remote(*self.args)
                self.replaced += 1
        raise AssertionError("unreachable")

    def close(self) -> None:
        for actor in self.actors:
            self.ray.kill(actor)


async def play_in_parallel(
    pool: RolloutPool,
    scenes: list[tuple[str, int, str]],
    next_scene: Callable[[], Awaitable[tuple[str, int, str] | None]],
    on_done: Callable[[Played], Awaitable[None]],
    workers: int,
) -> None:
    """Keep ``workers`` scenes in flight: ``scenes`` first (resumed ones: scene id, index, episode),
    then whatever ``next_scene`` opens (None: the loop's budget is all handed out)."""
    queue = list(scenes)
    running: dict[asyncio.Task[Played], int] = {}

    async def start(worker: int) -> bool:
        item = queue.pop(0) if queue else await next_scene()
        if item is None:
            return False
        running[asyncio.create_task(pool.play(worker, *item))] = worker
        return True

    for worker in range(workers):
        if not await start(worker):
            break
    try:
        while running:
            done, _ = await asyncio.wait(running, return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                worker = running.pop(task)
                await on_done(task.result())
                await start(worker)
    finally:
        for task in running:
            task.cancel()
