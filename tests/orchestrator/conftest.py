"""Fixtures of the orchestrator's integration tests: the real env, model and orchestrator services as
processes on the test Redis, with a tiny network served on the env's 2048-point clouds."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from services.common.clients.orchestrator import OrchestratorClient
from services.stack.processes import wait_ready

ENV_POINTS = 2048
TINY_SERVED = {"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": f'{{"n_points": {ENV_POINTS}}}'}


@pytest.fixture
def served_model() -> dict[str, str]:
    """How the model service's random init is configured (a test may override this fixture)."""
    return TINY_SERVED


@pytest.fixture
def stack(start_service, tmp_path: Path, served_model: dict[str, str]):  # noqa: ANN201 - 3 ServiceHandles
    """Started side by side, then each waited for: one's imports run while another waits on its own
    (the orchestrator is ready once env and model are)."""
    env = start_service("env", wait=False)
    model = start_service("model", extra_env={**served_model, "IFR_MODEL_JOB_THREADS": "1"}, wait=False)
    orch = start_service(
        "orchestrator",
        extra_env={
            "IFR_ORCH_POLICY_STORE": str(tmp_path / "policies"),
            "IFR_ORCH_RUN_LEASE_S": "2",
            "IFR_ORCH_RUN_POLL_S": "0.2",
        },
        wait=False,
    )
    for handle in (env, model, orch):
        wait_ready(handle.url, timeout=120, pid=handle.pid, log_path=handle.log_path)
    return env, model, orch


@pytest.fixture
def orchestrator(stack, tokens: dict[str, str]) -> Iterator[OrchestratorClient]:
    with OrchestratorClient(stack[2].url, tokens["evaluator"]) as client:
        yield client
