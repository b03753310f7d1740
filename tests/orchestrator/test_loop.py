"""Explore-train runs end to end through real processes (env, model, orchestrator) and Redis: a
tiny run raises validation F1 over the random init, and a kill -9 of the orchestrator mid-loop loses
and duplicates no replay record."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
import redis as redis_sync

from services.common.clients.model import ModelClient
from services.common.clients.orchestrator import OrchestratorClient
from services.common.errors import ApiError
from services.common.replay import ReplayRecord, stream_key
from services.common.schemas.runs import RunRequest, RunStatus
from services.nets.config import NetConfig

# The tiny test network cannot tell a switch from a towel on 2,048-point clouds (its validation F1
# stays at the random init's, whose picks hit triggers by chance); the CPU preset learns in two loops.
HAS_CPU_PRESET = hasattr(NetConfig, "cpu")

TINY_RUN = dict(
    room_types=["bathroom"],
    loops=2,
    interactions_per_loop=80,
    max_train_scenes=8,
    validation_scenes=3,
    epochs=4,
    seed=0,
)


def wait_run(client: OrchestratorClient, run_id: str, until, timeout: float = 600.0) -> RunStatus:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        status = client.run(run_id)
        if until(status):
            return status
        if status.status in {"FAILED", "STOPPED"}:
            raise AssertionError(f"run ended {status.status}: {status.message}\n{client.run_logs(run_id).logs}")
        time.sleep(0.2)
    raise AssertionError(f"run {run_id} timed out: {client.run(run_id)}\n{client.run_logs(run_id).logs}")


def replay_records(redis_url: str, stream: str) -> list[ReplayRecord]:
    client = redis_sync.Redis.from_url(redis_url)
    entries = client.xrange(stream_key(stream))
    client.close()
    return [ReplayRecord.model_validate_json(fields[b"record"]) for _, fields in entries]


@pytest.mark.skipif(not HAS_CPU_PRESET, reason="needs the model service's CPU preset")
@pytest.mark.parametrize("served_model", [{"IFR_MODEL_INIT_PRESET": "cpu"}])
def test_a_tiny_run_raises_validation_f1_over_the_random_init(orchestrator, redis_url) -> None:
    spec = {**TINY_RUN, "interactions_per_loop": 150, "max_train_scenes": 30, "validation_scenes": 5, "epochs": 8}
    status = orchestrator.start_run(RunRequest(run_id="tiny", **spec))
    assert status.status == "PENDING"
    assert orchestrator.start_run(RunRequest(run_id="tiny", **spec)).created_at == status.created_at
    done = wait_run(orchestrator, "tiny", lambda s: s.status == "SUCCEEDED")
    assert [s.loop for s in done.loops] == [0, 1]
    assert done.baseline_f1 is not None and done.validation_f1 is not None
    assert done.validation_f1 > done.baseline_f1, done.loops
    records = replay_records(redis_url, done.replay_stream)
    assert len(records) == done.interactions_total == sum(s.interactions for s in done.loops)
    assert {r.loop for r in records} == {0, 1} and all(r.run_id == "tiny" for r in records)
    assert len({r.record_id for r in records}) == len(records)
    assert {r.policy_version for r in records} == {"p0", "p1"} and done.policy_version == "p2"
    assert done.loops[0].policy["losses/approx_kl"] is not None
    assert "validation F1" in orchestrator.run_logs("tiny").logs


def test_kill_9_of_the_orchestrator_mid_loop_resumes_without_losing_a_record(stack, orchestrator, redis_url) -> None:
    _, _, orch = stack
    orchestrator.start_run(RunRequest(run_id="crash", **{**TINY_RUN, "loops": 1, "interactions_per_loop": 60}))
    wait_run(orchestrator, "crash", lambda s: s.phase == "EXPLORE" and s.interactions_spent >= 10)
    os.kill(orch.pid, signal.SIGKILL)
    orch.pid = 0
    stream = "run.crash"
    before = replay_records(redis_url, stream)
    assert 0 < len(before) < 60
    orch.start()
    done = wait_run(orchestrator, "crash", lambda s: s.status == "SUCCEEDED")
    after = replay_records(redis_url, stream)
    assert [r.record_id for r in after[: len(before)]] == [r.record_id for r in before]  # none lost
    assert len({r.record_id for r in after}) == len(after) == done.interactions_total  # none twice
    assert "resumed at EXPLORE of loop 0" in orchestrator.run_logs("crash").logs


def test_a_stopped_run_ends_stopped(orchestrator) -> None:
    orchestrator.start_run(RunRequest(run_id="halt", **TINY_RUN))
    wait_run(orchestrator, "halt", lambda s: s.phase == "EXPLORE" and s.interactions_spent > 0)
    assert orchestrator.stop_run("halt").stop_requested
    deadline = time.monotonic() + 60
    while orchestrator.run("halt").status != "STOPPED" and time.monotonic() < deadline:
        time.sleep(0.2)
    status = orchestrator.run("halt")
    assert status.status == "STOPPED" and status.finished_at is not None
    assert orchestrator.stop_run("halt").status == "STOPPED"  # idempotent


@pytest.mark.parametrize(("victim", "phase"), [("env", "EXPLORE"), ("model", "TRAIN")])
def test_kill_9_of_env_or_model_mid_run_is_survived_without_losing_a_record(
    stack, orchestrator, redis_url, tokens, victim: str, phase: str
) -> None:
    """The env mid-exploration, the model service mid-training job: started again, the run goes on
    from where it was and its replay holds each interaction once."""
    handle = {"env": stack[0], "model": stack[1]}[victim]
    run_id = f"kill-{victim}"
    # from scratch, as the evaluation trains: loop 0 explores with the random init its job starts from
    scratch = {"net_preset": "tiny", "net_overrides": {"n_points": 2048, "edge_init": "all_ones"}}
    with ModelClient(stack[1].url, tokens["evaluator"]) as model:
        served = model.models().serving
    orchestrator.start_run(
        RunRequest(run_id=run_id, **{**TINY_RUN, "loops": 1, "interactions_per_loop": 60, **scratch})
    )
    wait_run(orchestrator, run_id, lambda s: s.phase == phase and (phase != "EXPLORE" or s.interactions_spent >= 10))
    os.kill(handle.pid, signal.SIGKILL)
    handle.pid = 0
    time.sleep(1.0)  # the orchestrator meets a dead service, not just a slow one
    handle.start()
    done = wait_run(orchestrator, run_id, lambda s: s.status == "SUCCEEDED")
    records = replay_records(redis_url, f"run.{run_id}")
    assert len({r.record_id for r in records}) == len(records) == done.interactions_total == 60
    assert done.validation_f1 is not None
    explored = {r.model_version for r in records if r.loop == 0}
    assert len(explored) == 1 and next(iter(explored)).startswith("init-"), explored
    with ModelClient(stack[1].url, tokens["evaluator"]) as model:
        init = model.random_init({"preset": "tiny", **scratch["net_overrides"]}, seed=0)
    assert explored == {init.version} and init.version != served


SHIPPED = Path(__file__).resolve().parents[2] / "services" / "model" / "shipped"


@pytest.mark.parametrize("served_model", [{"IFR_MODEL_SHIPPED_DIR": str(SHIPPED)}])
def test_a_worse_model_never_replaces_the_served_one_and_force_needs_an_admin(
    stack, orchestrator, tokens, served_model
) -> None:
    """The shipped trained model is served; a tiny network trained on 80 interactions validates worse,
    so the gate keeps the served model and logs both figures. (Once, any run replaced it: after an admin's
    schema fuzz the demo served a random init without a word.)"""
    with ModelClient(stack[1].url, tokens["evaluator"]) as model:
        before = model.models()
    scratch = {"net_preset": "tiny", "net_overrides": {"n_points": 2048}}
    with pytest.raises(ApiError) as refused:
        orchestrator.start_run(RunRequest(run_id="forced", promote="force", **{**TINY_RUN, "loops": 1, **scratch}))
    assert refused.value.status == 403  # an evaluator may not force a promotion
    orchestrator.start_run(RunRequest(run_id="weak", **{**TINY_RUN, "loops": 1, **scratch}))
    done = wait_run(orchestrator, "weak", lambda s: s.status == "SUCCEEDED")
    (loop,) = done.loops
    assert loop.promoted is False and loop.served_f1 is not None and loop.validation_f1 is not None
    assert loop.validation_f1 < loop.served_f1
    with ModelClient(stack[1].url, tokens["evaluator"]) as model:
        after = model.models()
    assert (after.promoted, after.routes) == (before.promoted, before.routes)
    served = before.routes.get("bathroom") or before.promoted  # the bathroom specialist, where one ships
    assert f"kept {served} for bathroom" in orchestrator.run_logs("weak").logs
