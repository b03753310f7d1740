"""Training for the evaluation, through the orchestrator's explore-train runs API (POST /v1/runs, poll
GET /v1/runs/{id} until SUCCEEDED; the record names the model version it produced).

The whole contract with that API is ``submit_run`` + ``run_outcome``: if the orchestrator's field
names differ, adapt these two functions and nothing else. The run id is saved before polling, so an
interrupted ``ifr reproduce`` polls the same run again instead of training twice.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import httpx

from services.common.http_client import decode_response

TERMINAL = {"SUCCEEDED", "FAILED", "STOPPED", "CANCELLED"}
VERSION_KEYS = ("model_version", "result_version", "promoted_version", "version")


@dataclass(frozen=True)
class RunSpec:
    """One explore-train run of the evaluation; `body()` is what POST /v1/runs receives."""

    room_type: str
    policy: str  # "ppo" | "random"
    seed: int
    preset: str  # "cpu" | "paper"
    loops: int
    interactions_per_loop: int
    net_overrides: dict[str, Any] = field(default_factory=dict)

    def body(self) -> dict[str, Any]:
        """The RunRequest of this run: from scratch (a random init of the preset, explored with in
        loop 0), its versions left unpromoted so an evaluation never changes what the stack serves."""
        return {
            "room_types": [self.room_type],
            "policy": self.policy,
            "seed": self.seed,
            "net_preset": self.preset,
            "net_overrides": dict(self.net_overrides),
            "loops": self.loops,
            "interactions_per_loop": self.interactions_per_loop,
            "promote": False,
        }


@dataclass(frozen=True)
class RunOutcome:
    run_id: str
    model_version: str
    replay_stream: str | None


class RunFailed(RuntimeError):
    pass


def submit_run(client: httpx.Client, spec: RunSpec) -> str:
    record = decode_response(client.post("/v1/runs", json=spec.body()))
    return str(record.get("run_id") or record["id"])


def run_outcome(record: dict[str, Any]) -> RunOutcome | None:
    """None while the run is going; the outcome once SUCCEEDED; RunFailed otherwise."""
    status = str(record.get("status", "")).upper()
    if status not in TERMINAL:
        return None
    run_id = str(record.get("run_id") or record.get("id"))
    if status != "SUCCEEDED":
        raise RunFailed(f"run {run_id} ended {status}: {record.get('message') or record.get('error')}")
    version = next((record[k] for k in VERSION_KEYS if record.get(k)), None)
    if version is None:
        raise RunFailed(f"run {run_id} SUCCEEDED but its record names no model version: {sorted(record)}")
    return RunOutcome(run_id, str(version), record.get("replay_stream"))


def train_through_orchestrator(
    orchestrator_url: str,
    token: str,
    spec: RunSpec,
    *,
    run_id: str | None = None,
    on_submitted: Callable[[str], None] = lambda _id: None,
    progress: Callable[[str], None] = print,
    poll_s: float = 5.0,
    timeout_s: float = 24 * 3600.0,
) -> RunOutcome:
    """Submit (unless ``run_id`` names a run already submitted) and wait for the produced version."""
    headers = {"authorization": f"Bearer {token}"}
    with httpx.Client(base_url=orchestrator_url, headers=headers, timeout=60.0) as client:
        if run_id is not None and client.get(f"/v1/runs/{run_id}").status_code == 404:
            # saved by another orchestrator (results/state is committed, the orchestrator's Redis is not)
            progress(f"run {run_id} is unknown to this orchestrator: submitting the run again")
            run_id = None
        if run_id is None:
            run_id = submit_run(client, spec)
            on_submitted(run_id)
        deadline = time.monotonic() + timeout_s
        last = ""
        while time.monotonic() < deadline:
            record = decode_response(client.get(f"/v1/runs/{run_id}"))
            outcome = run_outcome(record)
            if outcome is not None:
                return outcome
            line = f"run {run_id}: {record.get('status')} {record.get('phase') or record.get('state') or ''}".strip()
            if line != last:
                progress(line)
                last = line
            time.sleep(poll_s)
    raise RunFailed(f"run {run_id} did not finish within {timeout_s:.0f} s")
