"""A participant sees its place in the evaluation queue and cancels its own submissions (real stack, two
evaluation workers): a queued one ends at once and gives its quota slot back, a running one ends at its
next task and keeps the slot (its policy has seen hidden scenes)."""

from __future__ import annotations

import pytest

from services.common.errors import ApiError
from services.common.schemas.submissions import SubmissionCreate
from tests.evaluator.conftest import wait_ended, wait_until

MODULE = "tests.evaluator.misbehaving"


def _submit(client, url: str, phase: str = "test") -> str:  # noqa: ANN001
    request = SubmissionCreate(phase=phase, mode="policy_server", name="queued", policy_url=url)
    return client.submit(request).submission_id


def test_queue_position_and_cancelling_a_queued_or_running_submission(eval_stack, start_policy) -> None:  # noqa: ANN001
    slow = start_policy(MODULE, "--kind", "slow", "--delay", "0.4")  # valid answers, ~0.4 s each
    holder_a = eval_stack.client(eval_stack.token("cancel-a"))
    holder_b = eval_stack.client(eval_stack.token("cancel-b"))
    waiting = eval_stack.client(eval_stack.token("cancel-c"))
    running = [_submit(holder_a, slow.url), _submit(holder_b, slow.url, phase="dev")]  # both workers busy
    try:
        for client, sid in zip((holder_a, holder_b), running, strict=True):
            wait_until(lambda c=client, s=sid: c.submission(s).status == "running", 60, "both evaluations running")
        first, second = _submit(waiting, slow.url), _submit(waiting, slow.url)  # the test phase's whole quota
        assert waiting.submission(first).queue_ahead == 2  # the two running
        assert waiting.submission(second).queue_ahead == 3  # ... and its own first
        assert {s.submission_id: s.queue_ahead for s in waiting.submissions().items} == {first: 2, second: 3}
        with pytest.raises(ApiError) as full:
            _submit(waiting, slow.url)
        assert full.value.status == 429

        # a queued submission: cancelled at once, its quota slot given back, the one behind moves up
        cancelled = waiting.cancel(first)
        assert cancelled.status == "cancelled" and cancelled.queue_ahead is None and cancelled.finished_at
        assert waiting.submission(second).queue_ahead == 2
        third = _submit(waiting, slow.url)  # the slot it gave back
        assert waiting.cancel(first).status == "cancelled"  # cancelling again is the same answer

        # a running one: told it is being cancelled, ended at its next task, the slot kept
        asked = holder_a.cancel(running[0])
        assert asked.status == "running" and asked.cancel_requested
        ended = wait_ended(holder_a, running[0], timeout=60)
        assert ended.status == "cancelled" and ended.failure is None and ended.tasks_done < ended.tasks_total
        _submit(holder_a, slow.url)  # its second of two
        with pytest.raises(ApiError) as kept:
            _submit(holder_a, slow.url)
        assert kept.value.status == 429  # the cancelled run still counts: it saw hidden scenes
        assert holder_a.cancel(running[0]).status == "cancelled"  # again: the same answer
        # nobody else's: another participant's cancel is a 404, as for an unknown id
        with pytest.raises(ApiError) as foreign:
            waiting.cancel(running[1])
        assert foreign.value.status == 404
    finally:  # free the workers for the next tests
        for client in (holder_a, holder_b, waiting):
            for s in client.submissions().items:
                if s.status in ("submitted", "running"):
                    client.cancel(s.submission_id)
    for sid in (second, third):  # queued ones at once, one that had started at its next task
        assert wait_ended(waiting, sid, timeout=60).status == "cancelled"
