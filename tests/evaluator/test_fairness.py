"""One participant's slow policies cannot hold the evaluation for everyone: a participant has one
submission evaluated at a time, so another participant's submission is taken by a free worker at once
(seen before: it waited 95 s behind a policy answering just under the call timeout, and could wait
30 min per such submission)."""

from __future__ import annotations

from services.common.schemas.submissions import SubmissionCreate
from services.stack.processes import stop
from tests.evaluator.conftest import EVAL_WORKERS, wait_ended

MODULE = "tests.evaluator.misbehaving"


def test_a_slow_participant_holds_one_worker_and_another_is_evaluated_meanwhile(
    eval_stack, start_policy, random_policy
) -> None:
    assert EVAL_WORKERS >= 2
    slow = start_policy(MODULE, "--kind", "slow", "--delay", "1.0")  # under the 3 s call timeout
    mallory, bob = eval_stack.client(eval_stack.token()), eval_stack.client(eval_stack.token())
    hog = SubmissionCreate(phase="dev", mode="policy_server", name="hog", policy_url=slow.url)
    hogs = [mallory.submit(hog).submission_id for _ in range(EVAL_WORKERS)]  # as many as there are workers
    honest = bob.submit(SubmissionCreate(phase="dev", mode="policy_server", name="ok", policy_url=random_policy.url))
    done = wait_ended(bob, honest.submission_id, timeout=90)
    assert done.status == "finished", done.failure
    states = [mallory.submission(h) for h in hogs]
    assert sorted(s.status for s in states) == ["running", "submitted"], states  # one at a time
    stop(slow.pid)  # the slow policy goes away: its submissions end (policy_error), one after the other
    first, second = sorted((wait_ended(mallory, h, timeout=120) for h in hogs), key=lambda s: s.started_at or 0)
    assert first.failure is not None and first.failure.category == "policy_error"
    assert second.started_at is not None and first.finished_at is not None
    assert second.started_at >= first.finished_at  # never two of one participant's at once
    assert done.finished_at is not None and done.finished_at < first.finished_at
