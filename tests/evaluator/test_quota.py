"""The daily quota per participant and phase: submissions count when made (so a burst cannot overrun
it), whatever their end, except an infrastructure failure, which gives the slot back; over the quota is
a 429 with the reset time; evaluators are not limited; resubmitting a client-chosen id is free."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import httpx
import pytest

from services.common.errors import ApiError
from services.common.schemas.submissions import SubmissionCreate
from tests.evaluator.conftest import DEV_QUOTA, wait_ended, wait_until


def _client_mode(client, name: str = "q", submission_id: str | None = None):  # noqa: ANN001, ANN202
    return client.submit(SubmissionCreate(phase="dev", mode="client", name=name, submission_id=submission_id))


def test_quota_counts_policy_failures_gives_infra_failures_back_and_answers_429(eval_stack, start_policy) -> None:
    token = eval_stack.token("quota-carol")
    client = eval_stack.client(token)
    first = _client_mode(client, submission_id="try-1")
    again = _client_mode(client, submission_id="try-1")
    assert again.submission_id == first.submission_id  # the same submission, not counted again

    # a policy that passes the handshake, then answers garbage: its fault, counted
    garbage = start_policy("tests.evaluator.misbehaving", "--kind", "garbage")
    failed = client.submit(SubmissionCreate(phase="dev", mode="policy_server", name="bad", policy_url=garbage.url))
    assert wait_ended(client, failed.submission_id).failure.category == "policy_error"

    slow = start_policy("tests.evaluator.misbehaving", "--kind", "slow", "--delay", "0.2")
    infra = client.submit(SubmissionCreate(phase="dev", mode="policy_server", name="slow", policy_url=slow.url))
    wait_until(lambda: client.submission(infra.submission_id).status == "running", 60, "the slow submission running")
    eval_stack.env.stop()  # the env service goes away mid-evaluation: not the participant's fault
    try:
        ended = wait_ended(client, infra.submission_id, timeout=120)
    finally:
        eval_stack.env.start(timeout=120)
    assert ended.status == "failed" and ended.failure.category == "infra_error", ended.failure

    # counted so far: the client-mode one and the policy_error; the infra_error gave its slot back
    for _ in range(DEV_QUOTA - 2):
        _client_mode(client)
    over = httpx.post(
        f"{eval_stack.evaluator.url}/v1/submissions",
        json={"phase": "dev", "mode": "client", "name": "one-too-many"},
        headers={"authorization": f"Bearer {token}"},
    )
    assert over.status_code == 429
    error = over.json()["error"]
    assert error["code"] == "quota_exceeded"
    midnight = (datetime.now(UTC) + timedelta(days=1)).strftime("%Y-%m-%dT00:00:00Z")
    assert over.headers["x-quota-reset"] == midnight and midnight in error["message"]
    assert 0 < int(over.headers["retry-after"]) <= 86400

    # quotas are per phase and per participant; evaluators are not limited
    assert client.submit(SubmissionCreate(phase="test", mode="client", name="q")).status == "submitted"
    assert _client_mode(eval_stack.client(eval_stack.token("quota-dave"))).status == "submitted"
    assert _client_mode(eval_stack.client(eval_stack.token("quota-judge", "evaluator"))).status == "submitted"
    with pytest.raises(ApiError) as still:
        _client_mode(client)
    assert still.value.status == 429
