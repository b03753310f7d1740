"""The contract with the orchestrator's runs API, as ``runs.py`` reads it: what is sent, and what a
run record must say before its model version is used."""

from __future__ import annotations

import pytest

from services.common.schemas.runs import RunRequest
from services.orchestrator.evaluation.runs import RunFailed, RunSpec, run_outcome


def test_the_body_is_a_valid_run_request_that_trains_from_scratch_without_promoting() -> None:
    """The orchestrator's RunRequest refuses unknown fields, so a body it would not read is an error
    here, not a run silently trained on the defaults (as the first version of this contract was)."""
    run = RunRequest.model_validate(RunSpec("kitchen", "random", 2, "cpu", 3, 300).body())
    assert run.room_types == ["kitchen"] and run.policy == "random" and run.seed == 2
    assert run.net_preset == "cpu" and run.net_overrides == {} and (run.loops, run.interactions_per_loop) == (3, 300)
    assert run.promote is False
    ablation = RunRequest.model_validate(RunSpec("bathroom", "ppo", 0, "cpu", 1, 1, {"edge_init": "all_ones"}).body())
    assert ablation.net_overrides == {"edge_init": "all_ones"}


def test_run_outcome_waits_for_success_and_needs_a_version() -> None:
    assert run_outcome({"run_id": "r1", "status": "RUNNING"}) is None
    done = run_outcome({"run_id": "r1", "status": "SUCCEEDED", "model_version": "v7", "replay_stream": "s"})
    assert done is not None and (done.model_version, done.replay_stream) == ("v7", "s")
    assert run_outcome({"id": "r2", "status": "succeeded", "result_version": "v8"}).model_version == "v8"  # type: ignore[union-attr]
    with pytest.raises(RunFailed, match="FAILED: out of memory"):
        run_outcome({"run_id": "r3", "status": "FAILED", "message": "out of memory"})
    with pytest.raises(RunFailed, match="names no model version"):
        run_outcome({"run_id": "r4", "status": "SUCCEEDED"})
