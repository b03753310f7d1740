"""More workers take more submissions with no other change: a standalone evaluation worker
(``python -m services.evaluator.standalone``, as on another machine) joins the consumer group next
to the evaluator service's own workers, and three submissions made together (by three participants: one
participant's submissions are evaluated one at a time) are evaluated side by side."""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import redis as redis_sync

from services.common.schemas.submissions import SubmissionCreate
from services.evaluator.records import TaskResult, tasks_key
from services.stack.processes import alive, spawn, stop
from tests.evaluator.conftest import EVAL_WORKERS, wait_ended, wait_until


def wait_joined(pid: int, log_path: Path, timeout: float = 60.0) -> None:
    """Until the worker says it reads the queue: two submissions made before it has joined would both
    go to the service's worker. (XINFO CONSUMERS cannot tell: the Redis here listed no consumer at
    all, not even the service's, for workers that had read the group for a minute without an entry.)"""

    def joined() -> bool:
        assert alive(pid), log_path.read_text(errors="replace")[-2000:]
        return f"worker {socket.gethostname()}-{pid}-" in (log_path.read_text() if log_path.exists() else "")

    wait_until(joined, timeout, "the standalone worker reading the queue")


def test_a_standalone_worker_takes_submissions_beside_the_services_own(eval_stack, start_policy) -> None:
    log_path = eval_stack.root / "evaluator-standalone.log"
    env = {**eval_stack.evaluator.env, "IFR_LOG_FILE": str(log_path), "IFR_EVALUATOR_WORKERS": "1"}
    worker = spawn([sys.executable, "-m", "services.evaluator.standalone"], env=env, log_path=log_path, pid_path=None)
    try:
        wait_joined(worker, log_path)
        slow = start_policy("tests.evaluator.misbehaving", "--kind", "slow", "--delay", "0.05")
        clients = [eval_stack.client(eval_stack.token()) for _ in range(EVAL_WORKERS + 1)]
        request = SubmissionCreate(phase="dev", mode="policy_server", name="side-by-side", policy_url=slow.url)
        made = [client.submit(request) for client in clients]
        for client, submitted in zip(clients, made, strict=True):
            assert wait_ended(client, submitted.submission_id, timeout=180).status == "finished"
    finally:
        stop(worker, expect="services.evaluator.standalone")
    r = redis_sync.Redis.from_url(eval_stack.redis_url)
    by = {}
    for submitted in made:
        results = r.hgetall(tasks_key(submitted.submission_id)).values()
        by[submitted.submission_id] = {TaskResult.model_validate_json(v).evaluated_by for v in results}
    assert all(len(workers) == 1 for workers in by.values())  # each submission by one worker...
    assert len(set.union(*by.values())) == len(made)  # ...and each by a different one
    assert any(f"-{worker}-" in name for workers in by.values() for name in workers)  # the standalone one
