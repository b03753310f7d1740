"""The contract with the orchestrator's runs API, as ``runs.py`` reads it: what is sent, and what a
run record must say before its model version is used."""

from __future__ import annotations

import pytest

from services.orchestrator.evaluation.runs import RunFailed, RunSpec, run_outcome


def test_run_request_carries_the_contract_fields_and_overrides_only_when_given() -> None:
    spec = RunSpec("bathroom", "ppo", 2, "cpu", 3, 300)
    assert spec.body() == {
        "room_type": "bathroom",
        "policy": "ppo",
        "seed": 2,
        "preset": "cpu",
        "loops": 3,
        "interactions_per_loop": 300,
    }
    assert RunSpec("bathroom", "ppo", 0, "cpu", 1, 1, {"edge_init": "all_ones"}).body()["net_overrides"] == {
        "edge_init": "all_ones"
    }


def test_run_outcome_waits_for_success_and_needs_a_version() -> None:
    assert run_outcome({"run_id": "r1", "status": "RUNNING"}) is None
    done = run_outcome({"run_id": "r1", "status": "SUCCEEDED", "model_version": "v7", "replay_stream": "s"})
    assert done is not None and (done.model_version, done.replay_stream) == ("v7", "s")
    assert run_outcome({"id": "r2", "status": "succeeded", "result_version": "v8"}).model_version == "v8"  # type: ignore[union-attr]
    with pytest.raises(RunFailed, match="FAILED: out of memory"):
        run_outcome({"run_id": "r3", "status": "FAILED", "message": "out of memory"})
    with pytest.raises(RunFailed, match="names no model version"):
        run_outcome({"run_id": "r4", "status": "SUCCEEDED"})
