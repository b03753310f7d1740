"""A restart mid-evaluation: the evaluator is SIGKILLed while its worker plays a submission; the
process started after it takes the abandoned queue entry over (XAUTOCLAIM once the entry has been idle
for the claim time) and resumes from the committed tasks. Nothing is lost, nothing counted twice."""

from __future__ import annotations

import os
import signal

import redis as redis_sync

from services.common.schemas.submissions import SubmissionCreate
from services.evaluator.queue import GROUP, STREAM
from services.evaluator.records import TaskResult, board_key, quota_key, tasks_key
from services.stack.processes import alive
from tests.evaluator.conftest import TASKS, wait_ended, wait_until


def test_a_submission_interrupted_by_a_restart_is_resumed_not_lost_nor_counted_twice(eval_stack, start_policy) -> None:
    slow = start_policy("tests.evaluator.misbehaving", "--kind", "slow", "--delay", "0.1")
    client = eval_stack.client(eval_stack.token("restart-alice"))
    submitted = client.submit(SubmissionCreate(phase="dev", mode="policy_server", name="slow", policy_url=slow.url))
    wait_until(lambda: client.submission(submitted.submission_id).tasks_done >= 3, 120, "3 tasks done", every=0.2)

    evaluator = eval_stack.evaluator
    old = evaluator.pid
    os.killpg(old, signal.SIGKILL)  # no graceful shutdown: the worker cannot hand anything back
    wait_until(lambda: not alive(old), 30, f"the killed evaluator (pid {old}) gone", every=0.05)
    evaluator.pid = 0
    evaluator.start(timeout=120)

    done = wait_ended(client, submitted.submission_id, timeout=180)
    assert done.status == "finished", done.failure
    assert done.tasks_done == TASKS and len(done.results) == 4

    r = redis_sync.Redis.from_url(eval_stack.redis_url)
    results = [TaskResult.model_validate_json(v) for v in r.hgetall(tasks_key(done.submission_id)).values()]
    assert sorted(t.task for t in results) == list(range(TASKS))  # every task once
    workers = {t.evaluated_by for t in results}
    assert len(workers) == 2  # tasks committed before the kill were kept, not replayed by the new worker
    assert r.scard(quota_key("dev", "restart-alice", done.quota_day)) == 1
    assert r.zscore(board_key("dev"), done.submission_id) is not None
    assert r.xpending(STREAM, GROUP)["pending"] == 0  # acknowledged once it ended
