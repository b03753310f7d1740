"""One task of a policy-server submission: the evaluator opens an env episode (the env enforces the
budget), sends the policy what the paper's agent may see, acts on the objects it names, asks it for the
graph at the end, and scores the graph against the ground truth with the shared scoring.

A malformed answer, an object outside the scene or one already acted on is a failed step: it uses one
action of the budget, reveals nothing, and its reason is recorded (and sent back as ``last_error``).
"""

from __future__ import annotations

import contextlib
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.common.clients.env import AsyncEnvClient
from services.common.schemas.models import InlineScene
from services.common.schemas.policy import EndReason, EpisodeEnd, PolicyObservation, PolicyPrediction, RevealedRow
from services.common.schemas.scenes import SceneView
from services.common.schemas.submissions import Task
from services.common.scoring import score_graph
from services.evaluator.policy_client import Malformed, PolicyClient
from services.evaluator.records import TaskResult


@dataclass
class Played:
    result: TaskResult
    errors: list[tuple[int, str]] = field(default_factory=list)  # (step, reason)


def graph_from_edges(edges: list[list[int]], n: int) -> np.ndarray | str:
    """The [N, N] adjacency of ``edges``, or the reason they are not a graph of this scene."""
    graph = np.zeros((n, n), dtype=bool)
    for trigger, responder in edges:
        if not (0 <= trigger < n and 0 <= responder < n):
            return f"edge [{trigger}, {responder}] names an object outside the scene (ids 0..{n - 1})"
        graph[trigger, responder] = True
    return graph


def score_task(
    task: Task, graph: np.ndarray, truth: np.ndarray, interactions: int, failed: int, worker: str, seconds: float
) -> TaskResult:
    s = score_graph(graph, truth)
    return TaskResult(
        task=task.task,
        scene_id=task.scene_id,
        room_type=task.room_type,
        budget_fraction=task.budget_fraction,
        num_objects=int(truth.shape[0]),
        interactions=interactions,
        failed_steps=failed,
        precision=s.precision,
        recall=s.recall,
        f1=s.f1,
        mcc=s.mcc,
        evaluated_by=worker,
        seconds=round(seconds, 3),
    )


def inline_scene(view: SceneView) -> InlineScene:
    """What the agent sees of a scene: clouds, centres, scales (no id, room type, split)."""
    return InlineScene(
        points=np.asarray(view.points, dtype=np.float32),
        centres=np.asarray(view.centres, dtype=np.float32),
        scales=np.asarray(view.scales, dtype=np.float32).reshape(-1),
    )


async def play_task(
    task: Task,
    policy: PolicyClient,
    env: AsyncEnvClient,
    scene: InlineScene,
    truth: np.ndarray,
    *,
    worker: str,
    time_left: Callable[[], float],
) -> Played:
    started = time.monotonic()
    n = int(truth.shape[0])
    episode = await env.create_episode(task.scene_id, budget_fraction=task.budget_fraction)
    budget = episode.budget
    opaque = str(uuid.uuid4())  # the policy never learns the env's episode id
    observed: dict[int, list[int]] = {}
    errors: list[tuple[int, str]] = []
    steps = 0
    reason: EndReason = "budget_spent"
    observation = PolicyObservation(
        episode_id=opaque, step=0, num_objects=n, budget=budget, budget_left=budget, scene=scene
    )
    try:
        while steps < budget:
            if len(observed) == n:
                reason = "all_touched"
                break
            answer = await policy.act(observation, time_left())
            error, revealed = None, None
            if isinstance(answer, Malformed):
                error = answer.reason
            elif answer.action == "stop":
                reason = "stopped"
                break
            else:
                object_id = int(answer.object_id)  # type: ignore[arg-type]  # 'act' carries one
                if not 0 <= object_id < n:  # never sent to env: its 422 would look like the system failing
                    error = f"object_id {object_id} is not in this scene (ids 0..{n - 1})"
                elif object_id in observed:
                    error = f"object {object_id} was already acted on"
                else:
                    answer_row = await env.interact(episode.episode_id, object_id)
                    observed[object_id] = sorted(c.object_id for c in answer_row.changed)
                    revealed = RevealedRow(object_id=object_id, changed=observed[object_id])
            if error is not None:
                errors.append((steps, error))
            steps += 1
            observation = PolicyObservation(
                episode_id=opaque,
                step=steps,
                num_objects=n,
                budget=budget,
                budget_left=budget - steps,
                revealed=revealed,
                last_error=error,
            )
        prediction = await policy.predict(EpisodeEnd(episode_id=opaque, reason=reason, interactions=len(observed)))
    finally:
        await _close(env, episode.episode_id)
    graph = _graph(prediction, n, steps, errors)
    result = score_task(task, graph, truth, len(observed), len(errors), worker, time.monotonic() - started)
    return Played(result, errors)


def _graph(prediction: PolicyPrediction | Malformed, n: int, steps: int, errors: list[tuple[int, str]]) -> np.ndarray:
    """The predicted graph; a malformed prediction counts as an empty one (and a failed step)."""
    if isinstance(prediction, Malformed):
        errors.append((steps, f"prediction: {prediction.reason}"))
        return np.zeros((n, n), dtype=bool)
    graph = graph_from_edges(prediction.edges, n)
    if isinstance(graph, str):
        errors.append((steps, f"prediction: {graph}"))
        return np.zeros((n, n), dtype=bool)
    return graph


async def _close(env: AsyncEnvClient, episode_id: str) -> None:
    with contextlib.suppress(Exception):  # an episode left open expires on its own; the score stands
        await env.close_episode(episode_id)
