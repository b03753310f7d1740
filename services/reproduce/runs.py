"""Training for the evaluation, through the orchestrator's explore-train runs API: POST /v1/runs a
``RunRequest``, poll GET /v1/runs/{id} until its ``RunStatus`` is SUCCEEDED, and use the model version
it names (services/common/schemas/runs.py, the wire models the orchestrator itself serves).

The run id is saved before polling, so an interrupted ``ifr reproduce`` polls the same run again
instead of training twice.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from services.common.clients.orchestrator import OrchestratorClient
from services.common.errors import ApiError
from services.common.schemas.runs import TERMINAL_RUN_STATES, RunRequest, RunStatus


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

    def request(self) -> RunRequest:
        """This run: from scratch (a random init of the preset, explored with in loop 0), its versions
        left unpromoted so an evaluation never changes what the stack serves."""
        return RunRequest.model_validate(
            {
                "room_types": [self.room_type],
                "policy": self.policy,
                "seed": self.seed,
                "net_preset": self.preset,
                "net_overrides": dict(self.net_overrides),
                "loops": self.loops,
                "interactions_per_loop": self.interactions_per_loop,
                "promote": False,
            }
        )

    def body(self) -> dict[str, Any]:
        """What POST /v1/runs receives: the fields this spec sets (the rest are the orchestrator's defaults)."""
        return self.request().model_dump(mode="json", exclude_unset=True)


@dataclass(frozen=True)
class RunOutcome:
    run_id: str
    model_version: str
    replay_stream: str | None


class RunFailed(RuntimeError):
    pass


def run_outcome(run: RunStatus) -> RunOutcome | None:
    """None while the run is going; the outcome once SUCCEEDED; RunFailed otherwise."""
    if run.status not in TERMINAL_RUN_STATES:
        return None
    if run.status != "SUCCEEDED":
        raise RunFailed(f"run {run.run_id} ended {run.status}: {run.message}")
    if run.model_version is None:
        raise RunFailed(f"run {run.run_id} SUCCEEDED but names no model version")
    return RunOutcome(run.run_id, run.model_version, run.replay_stream)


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
    with OrchestratorClient(orchestrator_url, token, timeout=60.0) as client:
        if run_id is not None and not _known(client, run_id):
            # saved by another orchestrator (results/state is committed, the orchestrator's Redis is not)
            progress(f"run {run_id} is unknown to this orchestrator: submitting the run again")
            run_id = None
        if run_id is None:
            run_id = client.start_run(spec.request()).run_id
            on_submitted(run_id)
        deadline = time.monotonic() + timeout_s
        last = ""
        while time.monotonic() < deadline:
            run = client.run(run_id)
            outcome = run_outcome(run)
            if outcome is not None:
                return outcome
            line = f"run {run_id}: {run.status} {run.phase}"
            if line != last:
                progress(line)
                last = line
            time.sleep(poll_s)
    raise RunFailed(f"run {run_id} did not finish within {timeout_s:.0f} s")


def _known(client: OrchestratorClient, run_id: str) -> bool:
    try:
        client.run(run_id)
    except ApiError as exc:
        if exc.status == 404:
            return False
        raise
    return True
