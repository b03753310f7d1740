"""A restart mid-evaluation: the orchestrator is SIGKILLed while its worker plays a submission; the
process started after it takes the abandoned queue entry over (XAUTOCLAIM once the entry has been idle
for the claim time) and resumes from the committed tasks. Nothing is lost, nothing counted twice."""

from __future__ import annotations

import os
import signal
import time

import redis as redis_sync

from services.common.schemas.submissions import SubmissionCreate
from services.orchestrator.submissions.queue import GROUP, STREAM
from services.orchestrator.submissions.records import TaskResult, board_key, quota_key
from services.stack.processes import alive
from tests.orchestrator.submissions.conftest import TASKS, wait_ended


def test_a_submission_interrupted_by_a_restart_is_resumed_not_lost_nor_counted_twice(
    eval_stack, start_policy
) -> None:
    slow = start_policy("tests.orchestrator.submissions.misbehaving", "--kind", "slow", "--delay", "0.1")
    client = eval_stack.client(eval_stack.token("restart-alice"))
    submitted = client.submit(SubmissionCreate(phase="dev", mode="policy_server", name="slow", policy_url=slow.url))
    deadline = time.monotonic() + 120
    while client.submission(submitted.submission_id).tasks_done < 3:
        assert time.monotonic() < deadline
        time.sleep(0.2)

    orchestrator = eval_stack.orchestrator
    old = orchestrator.pid
    os.killpg(old, signal.SIGKILL)  # no graceful shutdown: the worker cannot hand anything back
    while alive(old):
        time.sleep(0.05)
    orchestrator.pid = 0
    orchestrator.start(timeout=120)

    done = wait_ended(client, submitted.submission_id, timeout=180)
    assert done.status == "finished", done.failure
    assert done.tasks_done == TASKS and len(done.results) == 4

    r = redis_sync.Redis.from_url(eval_stack.redis_url)
    results = [TaskResult.model_validate_json(v) for v in r.hgetall(f"ifr:sub:{done.submission_id}:tasks").values()]
    assert sorted(t.task for t in results) == list(range(TASKS))  # every task once
    workers = {t.evaluated_by for t in results}
    assert len(workers) == 2  # tasks committed before the kill were kept, not replayed by the new worker
    assert r.scard(quota_key("dev", "restart-alice", done.quota_day)) == 1
    assert r.zscore(board_key("dev"), done.submission_id) is not None
    assert r.xpending(STREAM, GROUP)["pending"] == 0  # acknowledged once it ended
