"""A participant's client for client-driven mode: opens each task's episode through the evaluator,
plays it on the env service with its own participant token, and posts the graph. The decisions come
from the shipped policies' classes, called in process (the same code as their servers)."""

from __future__ import annotations

import asyncio
import uuid

import numpy as np

from services.common.clients.env import AsyncEnvClient
from services.common.clients.evaluator import EvaluatorClient
from services.common.schemas.policy import EpisodeEnd, PolicyObservation, RevealedRow
from services.common.schemas.submissions import Submission
from services.evaluator.play import inline_scene


async def _play_task(policy, env: AsyncEnvClient, evaluator: EvaluatorClient, submission: Submission, task: int):  # noqa: ANN001, ANN202
    entry = submission.tasks[task]
    episode = await asyncio.to_thread(evaluator.open_task, submission.submission_id, task)
    scene = inline_scene(await env.get_scene(entry.scene_id))
    n, budget, opaque = episode.num_objects, episode.budget, str(uuid.uuid4())
    observation = PolicyObservation(
        episode_id=opaque,
        step=0,
        num_objects=n,
        budget=budget,
        budget_left=budget,
        scene=scene,
        revealed=None,
        last_error=None,
    )
    touched = 0
    reason = "budget_spent"
    while touched < budget:
        action = await policy.act(observation)
        if action.action == "stop":
            reason = "stopped"
            break
        answer = await env.interact(episode.episode_id, int(action.object_id))
        touched += 1
        row = RevealedRow(object_id=int(action.object_id), changed=sorted(c.object_id for c in answer.changed))
        observation = PolicyObservation(
            episode_id=opaque,
            step=touched,
            num_objects=n,
            budget=budget,
            budget_left=budget - touched,
            scene=None,
            revealed=row,
            last_error=None,
        )
    prediction = await policy.predict(EpisodeEnd(episode_id=opaque, reason=reason, interactions=touched))  # type: ignore[arg-type]
    return await asyncio.to_thread(evaluator.predict, submission.submission_id, task, prediction.edges)


def play_submission(policy, env_url: str, evaluator: EvaluatorClient, submission: Submission) -> None:  # noqa: ANN001
    async def run() -> None:
        env = AsyncEnvClient(env_url, evaluator.token)
        try:
            for task in range(len(submission.tasks)):
                await _play_task(policy, env, evaluator, submission, task)
        finally:
            await env.aclose()

    asyncio.run(run())


def edges_of(graph: np.ndarray) -> list[list[int]]:
    return [[int(i), int(j)] for i, j in np.argwhere(graph)]
