"""One task of a policy-server submission: the evaluator opens an env episode with the system's episode
client (``services.common.clients.episode``; the env enforces the budget), sends the policy what the
paper's agent may see, acts on the objects it names, asks it for the graph at the end, and scores the
graph against the ground truth with the shared scoring.

A malformed answer, an object outside the scene or one already acted on is a failed step: it uses one
action of the budget, reveals nothing, and its reason is recorded (and sent back as ``last_error``).
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.common.clients.env import AsyncEnvClient
from services.common.clients.episode import Choice, EpisodeSession, Failed, play
from services.common.schemas.models import InlineScene
from services.common.schemas.policy import EpisodeEnd, PolicyObservation, PolicyPrediction, RevealedRow
from services.common.schemas.scenes import SceneView
from services.common.schemas.submissions import Task
from services.common.scoring import score_graph
from services.evaluator.policy_client import Malformed, PolicyCalls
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
    policy: PolicyCalls,
    env: AsyncEnvClient,
    scene: InlineScene,
    truth: np.ndarray,
    *,
    worker: str,
    time_left: Callable[[], float],
) -> Played:
    """The task's episode through the system's episode client (``services.common.clients.episode``): the
    policy picks, a refused answer is the session's failed step, env judges the budget. Every exception
    of ``policy`` (PolicyTimeout, PolicyUnreachable) passes through untouched: the worker makes it the
    policy's failure."""
    started = time.monotonic()
    n = int(truth.shape[0])
    async with await EpisodeSession.open(env, task.scene_id, budget_fraction=task.budget_fraction) as session:
        picker = _PolicyPicker(policy, n, scene, time_left)
        reason = await play(session, picker.pick, picker.revealed)
        if reason == "all_touched" and session.budget_left == 0:
            # both at once (a budget of N, every object touched): the policy is told 'budget_spent', as
            # it always was here (the budget was the first end checked)
            reason = "budget_spent"
        interactions = len(session.observed)
        end = EpisodeEnd(episode_id=picker.opaque, reason=reason, interactions=interactions)
        prediction = await policy.predict(end)
        errors = list(session.failed)
        steps = session.steps
    graph = _graph(prediction, n, steps, errors)
    result = score_task(task, graph, truth, interactions, len(errors), worker, time.monotonic() - started)
    result.step_ms = [round(ms, 2) for ms in picker.step_ms]
    return Played(result, errors)


class _PolicyPicker:
    """Asks the policy for each step: the observation of step k carries what step k-1 revealed or why it
    failed. An answer is checked here, before env is ever called: malformed, an object outside the scene
    (``0 <= id < n``) or one already acted on is a ``Failed`` step (one action of the budget, nothing
    revealed; env would answer a repeat for free, and a bad id with a 422 that looks like the system failing)."""

    def __init__(self, policy: PolicyCalls, n: int, scene: InlineScene, time_left: Callable[[], float]) -> None:
        self.policy = policy
        self.n = n
        self.scene: InlineScene | None = scene  # sent once, with step 0
        self.time_left = time_left
        self.opaque = str(uuid.uuid4())  # the policy never learns the env's episode id
        self.last_row: RevealedRow | None = None
        self.last_error: str | None = None
        self.step_ms: list[float] = []  # each act call's round trip (the leaderboard's per-step latency)

    def observation(self, session: EpisodeSession) -> PolicyObservation:
        observation = PolicyObservation(
            episode_id=self.opaque,
            step=session.steps,  # failed steps included
            num_objects=self.n,
            budget=session.budget,
            budget_left=session.budget_left,
            scene=self.scene,
            revealed=self.last_row,
            last_error=self.last_error,
        )
        self.scene, self.last_row, self.last_error = None, None, None
        return observation

    async def pick(self, session: EpisodeSession) -> Choice:
        observation = self.observation(session)
        started = time.perf_counter()
        answer = await self.policy.act(observation, self.time_left())
        self.step_ms.append((time.perf_counter() - started) * 1e3)
        if isinstance(answer, Malformed):
            return self._failed(answer.reason)
        if answer.action == "stop":
            return None
        object_id = int(answer.object_id)  # type: ignore[arg-type]  # 'act' carries one
        if not 0 <= object_id < self.n:  # never sent to env: its 422 would look like the system failing
            return self._failed(f"object_id {object_id} is not in this scene (ids 0..{self.n - 1})")
        if object_id in session.observed:
            return self._failed(f"object {object_id} was already acted on")
        return object_id

    def _failed(self, reason: str) -> Failed:
        self.last_error = reason
        return Failed(reason)

    async def revealed(self, object_id: int, row: list[int]) -> None:
        self.last_row = RevealedRow(object_id=object_id, changed=row)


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
