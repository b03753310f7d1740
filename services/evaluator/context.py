"""What the submissions and leaderboard routes need, built once in the evaluator's lifespan."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from services.common.clients.env import AsyncEnvClient
from services.common.errors import ApiError
from services.common.policy_server import protocol_spec
from services.evaluator.addresses import AllowedAddresses
from services.evaluator.phases import PhaseConfig
from services.evaluator.records import SubmissionStore
from services.evaluator.worker import Truths


@dataclass
class SubmissionsContext:
    store: SubmissionStore
    phases: dict[str, PhaseConfig]
    allowed: AllowedAddresses
    env: AsyncEnvClient
    truths: Truths
    client_deadline_s: float
    call_timeout_s: float = 10.0  # the handshake's, as each call's of an evaluation

    def phase(self, name: str) -> PhaseConfig:
        """The phase, or 409 when this server does not run it (a final phase of 0 scenes)."""
        if name not in self.phases:
            raise ApiError(409, "phase_unavailable", f"the {name} phase is not configured on this server")
        return self.phases[name]

    def protocol_spec(self) -> dict[str, Any]:
        return protocol_spec()
