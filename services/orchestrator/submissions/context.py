"""What the submissions and leaderboard routes need, built once in the orchestrator's lifespan."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from services.common.clients.env import AsyncEnvClient
from services.orchestrator.submissions.addresses import AllowedAddresses
from services.orchestrator.submissions.phases import PhaseConfig
from services.orchestrator.submissions.records import SubmissionStore
from services.orchestrator.submissions.worker import Truths


@dataclass
class SubmissionsContext:
    store: SubmissionStore
    phases: dict[str, PhaseConfig]
    allowed: AllowedAddresses
    env: AsyncEnvClient
    truths: Truths
    client_deadline_s: float

    def protocol_spec(self) -> dict[str, Any]:
        from services.policies.server import protocol_spec

        return protocol_spec()
