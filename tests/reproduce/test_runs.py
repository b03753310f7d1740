"""The evaluation's side of the orchestrator's runs API (evaluation/runs.py): what is sent, and what a
run's status must say before its model version is used."""

from __future__ import annotations

import pytest

from services.common.schemas.runs import RunRequest, RunStatus
from services.reproduce.runs import RunFailed, RunSpec, run_outcome


def test_the_body_is_a_valid_run_request_that_trains_from_scratch_without_promoting() -> None:
    """The orchestrator's RunRequest refuses unknown fields, so a body it would not read is an error
    here, not a run silently trained on the defaults (as the first version of this contract was)."""
    run = RunRequest.model_validate(RunSpec("kitchen", "random", 2, "cpu", 3, 300).body())
    assert run.room_types == ["kitchen"] and run.policy == "random" and run.seed == 2
    assert run.net_preset == "cpu" and run.net_overrides == {} and (run.loops, run.interactions_per_loop) == (3, 300)
    assert run.promote is False
    ablation = RunRequest.model_validate(RunSpec("bathroom", "ppo", 0, "cpu", 1, 1, {"edge_init": "all_ones"}).body())
    assert ablation.net_overrides == {"edge_init": "all_ones"}
    # only what the spec sets is sent: the orchestrator's own defaults (epochs, PPO setting) apply
    assert "epochs" not in RunSpec("kitchen", "ppo", 0, "cpu", 1, 1).body()


def test_a_spec_the_orchestrator_would_refuse_fails_before_it_is_sent() -> None:
    with pytest.raises(ValueError, match="room_types"):
        RunSpec("garage", "ppo", 0, "cpu", 1, 1).request()


def _status(**fields: object) -> RunStatus:
    base = {
        "run_id": "r1",
        "owner": "lead",
        "status": "RUNNING",
        "request": RunRequest(),
        "created_at": 0.0,
        "replay_stream": "run.r1",
    }
    return RunStatus.model_validate({**base, **fields})


def test_run_outcome_waits_for_success_and_needs_a_version() -> None:
    assert run_outcome(_status()) is None
    done = run_outcome(_status(status="SUCCEEDED", model_version="v7"))
    assert done is not None and (done.run_id, done.model_version, done.replay_stream) == ("r1", "v7", "run.r1")
    with pytest.raises(RunFailed, match="FAILED: out of memory"):
        run_outcome(_status(status="FAILED", message="out of memory"))
    with pytest.raises(RunFailed, match="STOPPED"):
        run_outcome(_status(status="STOPPED", model_version="v7"))
    with pytest.raises(RunFailed, match="names no model version"):
        run_outcome(_status(status="SUCCEEDED"))
