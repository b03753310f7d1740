"""Client-driven mode end to end: the participant opens each task's episode, plays it on the env
service with its own token (the env enforces the budget) and posts its graph; the server scores it.
The reference's decisions come from the model service through the participant's own token."""

from __future__ import annotations

import pytest

from services.common.clients.model import AsyncModelClient
from services.common.errors import ApiError
from services.common.schemas.submissions import SubmissionCreate
from services.policies.random import RandomPolicy
from services.policies.reference import ReferencePolicy
from tests.evaluator.client_play import play_submission
from tests.evaluator.conftest import TASKS, wait_ended


def _client_submission(client, phase: str, name: str):  # noqa: ANN001, ANN202
    return client.submit(SubmissionCreate(phase=phase, mode="client", name=name))


def test_both_policies_in_client_mode_reference_far_above_random(eval_stack, random_policy) -> None:
    token = eval_stack.token()
    client = eval_stack.client(token)
    scores = {}
    for phase in ("dev", "test"):
        for name, policy in (
            ("random", RandomPolicy(0)),
            ("reference", ReferencePolicy(AsyncModelClient(eval_stack.model.url, token, timeout=60))),
        ):
            submission = _client_submission(client, phase, name)
            assert submission.status == "submitted" and len(submission.tasks) == TASKS
            if phase == "test":
                assert all(t.scene_id.startswith("hidden-") for t in submission.tasks)
            play_submission(policy, eval_stack.env.url, client, submission)
            done = client.submission(submission.submission_id)
            assert done.status == "finished" and done.tasks_done == TASKS and all(t.done for t in done.tasks)
            scores[phase, name] = client.leaderboard_entry(submission.submission_id).scores
    print({k: v["f1@0.2"] for k, v in scores.items()})
    for phase in ("dev", "test"):
        assert scores[phase, "reference"]["f1@0.2"] > scores[phase, "random"]["f1@0.2"] + 0.15

    # the same random policy as a policy server on the same phase: the same scenes in the same order,
    # the same scores (the scene order is fixed per phase, the evaluator's scoring is the client mode's)
    served = client.submit(
        SubmissionCreate(phase="dev", mode="policy_server", name="random", policy_url=random_policy.url)
    )
    done = wait_ended(client, served.submission_id)
    assert done.status == "finished"
    served_scores = client.leaderboard_entry(served.submission_id).scores
    assert {k: v for k, v in served_scores.items() if not k.startswith("step_ms")} == scores["dev", "random"]


def test_a_task_has_one_episode_with_the_phase_budget_and_one_prediction(eval_stack) -> None:
    client = eval_stack.client(eval_stack.token())
    submission = _client_submission(client, "test", "once")
    first = client.open_task(submission.submission_id, 1)
    again = client.open_task(submission.submission_id, 1)
    assert first.episode_id == again.episode_id  # idempotent: no second budget on the scene
    task = submission.tasks[1]
    assert first.scene_id == task.scene_id
    assert first.budget == max(1, int(task.budget_fraction * first.num_objects + 1e-9))
    with pytest.raises(ApiError) as bad:
        client.predict(submission.submission_id, 1, [[first.num_objects, 0]])
    assert bad.value.status == 422 and bad.value.code == "invalid_edges"
    accepted = client.predict(submission.submission_id, 1, [])
    assert accepted.tasks_left == TASKS - 1 and accepted.status == "running"
    with pytest.raises(ApiError) as twice:
        client.predict(submission.submission_id, 1, [])
    assert twice.value.status == 409 and twice.value.code == "task_done"
    with pytest.raises(ApiError) as unopened:
        client.predict(submission.submission_id, 2, [])
    assert unopened.value.status == 409 and unopened.value.code == "episode_not_opened"
