"""Policy-server mode end to end: the shipped reference and random policy servers submitted to the dev
phase and to the hidden test phase, evaluated by the evaluator service's workers, scored on its side."""

from __future__ import annotations

from services.common.schemas.submissions import SubmissionCreate
from tests.evaluator.conftest import BUDGETS, TASKS, wait_ended


def _submit(client, name: str, url: str, phase: str = "dev", encoding: str = "binary"):  # noqa: ANN001, ANN202
    request = SubmissionCreate(phase=phase, mode="policy_server", name=name, policy_url=url, encoding=encoding)
    return client.submit(request)


def test_reference_scores_far_above_random_on_both_phases(eval_stack, random_policy, reference_policy) -> None:
    client = eval_stack.client(eval_stack.token())
    scores = {}
    for phase in ("dev", "test"):
        ids = {
            "reference": _submit(client, "Ours-Final", reference_policy.url, phase).submission_id,
            "random": _submit(client, "Random", random_policy.url, phase).submission_id,
        }
        for kind, submission_id in ids.items():
            done = wait_ended(client, submission_id, timeout=240)
            assert done.status == "finished", done.failure
            assert done.tasks_done == done.tasks_total == TASKS
            assert done.tasks == []  # a policy server's tasks (hidden scene ids) stay on the server
            assert {(r.room_type, r.budget) for r in done.results} == {
                (rt, b) for rt in ("bathroom", "bedroom") for b in BUDGETS
            }
            assert all(r.mean_interactions >= 1 for r in done.results)
            scores[phase, kind] = client.leaderboard_entry(submission_id).scores
    print({k: (v["f1@0.2"], v["f1@0.1"], v["mcc@0.2"]) for k, v in scores.items()})
    for phase in ("dev", "test"):
        assert scores[phase, "reference"]["f1@0.2"] > scores[phase, "random"]["f1@0.2"] + 0.15
