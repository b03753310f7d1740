"""Orchestrator settings: ``IFR_ORCH_*``, falling back to the shared ``IFR_*`` names."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, SecretStr
from pydantic_settings import SettingsConfigDict

from services.common.settings import DEFAULT_PORTS, ServiceSettings


class OrchestratorSettings(ServiceSettings):
    model_config = SettingsConfigDict(env_prefix="IFR_ORCH_", extra="ignore")

    port: int = DEFAULT_PORTS["orchestrator"]
    env_url: str = "http://127.0.0.1:8001"
    model_url: str = "http://127.0.0.1:8002"
    policy_store: Path = Field(Path("var/policies"), description="policy checkpoints, one directory per run")
    run_lease_s: float = Field(10.0, gt=0, description="a run's process lease; a dead process frees it after this")
    run_poll_s: float = Field(1.0, gt=0, description="how often the worker looks for runs and polls jobs")
    run_worker: bool = Field(True, description="drive runs in this process")

    # --- remote evaluation (submissions/) ---
    eval_test_seed: SecretStr | None = Field(
        None, description="IFR_EVAL_TEST_SEED: the hidden test phase's seed (server only, >= 2**32); unset: none"
    )
    eval_room_types: str = Field("kitchen,bathroom,bedroom,living_room", description="room types of both phases")
    eval_dev_scenes: int = Field(5, ge=1, le=90, description="dev phase: public test-split scenes per room type")
    eval_test_scenes: int = Field(20, ge=1, le=90, description="test phase: hidden scenes per room type")
    eval_budgets: str = Field("0.1,0.2", description="budget fractions every scene is played at")
    eval_dev_quota: int = Field(50, ge=0, description="dev submissions per participant and UTC day")
    eval_test_quota: int = Field(3, ge=0, description="test submissions per participant and UTC day")
    eval_workers: int = Field(
        4,
        ge=0,
        description="evaluation consumers in this process (0: only standalone ones); each mostly waits on a "
        "policy server, so several share a core, and one participant holds at most one of them",
    )
    eval_claim_idle_s: float = Field(
        60.0, gt=0, description="a submission whose worker sent no heartbeat for this long is taken over"
    )
    eval_poll_s: float = Field(1.0, gt=0, description="how long a worker blocks waiting for a submission")
    policy_call_timeout_s: float = Field(10.0, gt=0, description="one call to a policy server")
    policy_submission_timeout_s: float = Field(1800.0, gt=0, description="evaluation time of one submission")
    policy_max_failed_steps: int = Field(
        20, ge=0, description="malformed answers a submission may give before it fails"
    )
    policy_allowed_networks: str = Field(
        "127.0.0.0/8,::1/128", description="where policy servers may be (CIDRs, comma-separated): loopback by default"
    )
    client_deadline_s: float = Field(86400.0, gt=0, description="a client-driven submission must be complete by then")
