"""One task of a policy-server submission, played through the system's episode client, in process: what
the policy is sent at each step (failed steps counted, the budget left, the revealed row, the last error),
that env is called only with an object in the scene not acted on before, what is predicted and scored,
and that a policy client's exception leaves play untouched (the worker makes it the policy's fault)."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest

from services.common.schemas.episodes import Episode, InteractionResult, StateChange
from services.common.schemas.models import InlineScene
from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyObservation, PolicyPrediction
from services.common.schemas.submissions import Task
from services.evaluator.play import play_task
from services.evaluator.policy_client import Malformed, PolicyTimeout

N = 5
ROWS = {0: [1], 1: [], 2: [0, 3], 3: [], 4: [2]}  # what acting on each object changes


class FakeEnv:
    """An env of one scene: the budget it grants, and every call it receives."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.calls: list[tuple[str, Any]] = []
        self.acted: list[int] = []

    async def create_episode(self, scene_id: str, **kwargs: Any) -> Episode:
        self.calls.append(("create", {"scene_id": scene_id, **{k: v for k, v in kwargs.items() if v is not None}}))
        return Episode(
            episode_id="env-episode-1", scene_id=scene_id, owner="evaluator", num_objects=N, budget=self.budget,
            budget_left=self.budget, status="open", created_at=0.0, idle_ttl_s=60,
        )

    async def interact(self, episode_id: str, object_id: int) -> InteractionResult:
        assert 0 <= object_id < N and object_id not in self.acted, f"env called with {object_id}"
        self.calls.append(("interact", object_id))
        self.acted.append(object_id)
        return InteractionResult(
            episode_id=episode_id, object_id=object_id, step=len(self.acted) - 1,
            changed=[StateChange(object_id=j, states={"isToggled": True}) for j in ROWS[object_id]],
            repeated=False, budget_left=self.budget - len(self.acted), truncated=len(self.acted) >= self.budget,
        )

    async def close_episode(self, episode_id: str) -> None:
        self.calls.append(("close", episode_id))


class ScriptedPolicy:
    """Answers act from ``answers`` in order (then stops) and records every observation."""

    def __init__(self, answers: list[Any], prediction: Any = None) -> None:
        self.answers = list(answers)
        self.prediction = prediction or PolicyPrediction(edges=[[2, 0], [2, 3]])
        self.observations: list[PolicyObservation] = []
        self.ends: list[EpisodeEnd] = []

    async def act(self, observation: PolicyObservation, deadline_s: float | None = None) -> Any:
        self.observations.append(observation)
        answer = self.answers.pop(0) if self.answers else PolicyAction(action="stop")
        if isinstance(answer, Exception):
            raise answer
        return answer

    async def predict(self, end: EpisodeEnd, deadline_s: float | None = None) -> Any:
        self.ends.append(end)
        return self.prediction


def _act(i: int) -> PolicyAction:
    return PolicyAction(action="act", object_id=i)


def _play(env: FakeEnv, policy: ScriptedPolicy):  # noqa: ANN202
    truth = np.zeros((N, N), dtype=bool)
    for i, row in ROWS.items():
        truth[i, row] = True
    corners = np.array([[x, y, z] for x in (-0.3, 0.3) for y in (-0.3, 0.3) for z in (-0.3, 0.3)], np.float32)
    scene = InlineScene(
        points=np.stack([corners] * N), centres=np.zeros((N, 3), np.float32), scales=np.ones(N, np.float32)
    )
    task = Task(task=3, scene_id="hidden-kitchen-abc", room_type="kitchen", budget_fraction=0.8)
    return asyncio.run(
        play_task(task, policy, env, scene, truth, worker="w-1", time_left=lambda: 5.0)  # type: ignore[arg-type]
    )


def test_failed_steps_use_the_budget_reveal_nothing_and_never_reach_env() -> None:
    env = FakeEnv(budget=4)
    answers = [Malformed("answer is not JSON"), _act(2), _act(N + 3), _act(2)]  # the budget ends with the 4th
    policy = ScriptedPolicy(answers)
    played = _play(env, policy)

    seen = [o.model_dump(exclude_none=True, exclude={"scene"}) for o in policy.observations]
    opaque = policy.observations[0].episode_id
    base = {"episode_id": opaque, "num_objects": N, "budget": 4}
    assert seen == [
        {**base, "step": 0, "budget_left": 4},
        {**base, "step": 1, "budget_left": 3, "last_error": "answer is not JSON"},
        {**base, "step": 2, "budget_left": 2, "revealed": {"object_id": 2, "changed": [0, 3]}},
        {**base, "step": 3, "budget_left": 1, "last_error": f"object_id {N + 3} is not in this scene (ids 0..{N - 1})"},
    ]
    assert policy.observations[0].scene is not None and all(o.scene is None for o in policy.observations[1:])
    assert env.calls == [
        ("create", {"scene_id": "hidden-kitchen-abc", "budget_fraction": 0.8}),
        ("interact", 2),
        ("close", "env-episode-1"),
    ]
    assert opaque != "env-episode-1"  # the policy never learns env's id
    assert policy.ends == [EpisodeEnd(episode_id=opaque, reason="budget_spent", interactions=1)]
    assert played.errors == [
        (0, "answer is not JSON"),
        (2, f"object_id {N + 3} is not in this scene (ids 0..{N - 1})"),
        (3, "object 2 was already acted on"),
    ]
    result = played.result
    assert (result.task, result.interactions, result.failed_steps, result.evaluated_by) == (3, 1, 3, "w-1")
    assert (result.precision, result.recall) == (1.0, 0.5)  # both predicted edges are true, 2 of the 4


def test_a_stop_ends_the_episode_and_a_bad_prediction_is_an_empty_graph_and_a_failed_step() -> None:
    env = FakeEnv(budget=4)
    policy = ScriptedPolicy([_act(0), PolicyAction(action="stop")], prediction=PolicyPrediction(edges=[[0, N]]))
    played = _play(env, policy)
    assert [c for c in env.calls if c[0] == "interact"] == [("interact", 0)]
    assert policy.ends[0].reason == "stopped" and policy.ends[0].interactions == 1
    assert played.errors == [(1, f"prediction: edge [0, {N}] names an object outside the scene (ids 0..{N - 1})")]
    assert played.result.f1 == 0.0 and played.result.failed_steps == 1


def test_every_object_touched_with_the_budget_spent_is_told_as_the_budget_spent() -> None:
    env = FakeEnv(budget=N)
    policy = ScriptedPolicy([_act(i) for i in range(N)])
    played = _play(env, policy)
    assert played.result.interactions == N and played.errors == [] and len(policy.observations) == N
    assert policy.ends[0].reason == "budget_spent"  # as the evaluator always said (its budget check came first)
    assert env.calls[-1] == ("close", "env-episode-1")


@pytest.mark.parametrize("error", [PolicyTimeout("no answer within 3 s"), RuntimeError("anything else")])
def test_an_exception_of_the_policy_client_passes_through_and_the_episode_is_closed(error: Exception) -> None:
    env = FakeEnv(budget=4)
    policy = ScriptedPolicy([_act(1), error])
    with pytest.raises(type(error)):
        _play(env, policy)
    assert env.calls[-1] == ("close", "env-episode-1") and policy.ends == []
