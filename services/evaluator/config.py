"""Evaluator settings: ``IFR_EVALUATOR_*``, falling back to the shared ``IFR_*`` names (so
``IFR_REDIS_URL``, ``IFR_ENV_URL`` and ``IFR_EVAL_TEST_SEED`` serve it as they serve the others).

The HTTP service (``python -m services.evaluator``) and the standalone workers
(``python -m services.evaluator.standalone``) read the same settings."""

from __future__ import annotations

from pydantic import Field, SecretStr
from pydantic_settings import SettingsConfigDict

from services.common.settings import DEFAULT_PORTS, ServiceSettings, service_url


class EvaluatorSettings(ServiceSettings):
    model_config = SettingsConfigDict(env_prefix="IFR_EVALUATOR_", extra="ignore")

    port: int = DEFAULT_PORTS["evaluator"]
    env_url: str = Field(service_url("127.0.0.1", DEFAULT_PORTS["env"]), description="the env service (IFR_ENV_URL)")
    # not called: the system's own services, which a policy_url may never name (with Redis and this one)
    url: str | None = Field(None, description="IFR_EVALUATOR_URL: this service as the others reach it (refused too)")
    model_url: str = Field(service_url("127.0.0.1", DEFAULT_PORTS["model"]), description="IFR_MODEL_URL")
    orch_url: str = Field(service_url("127.0.0.1", DEFAULT_PORTS["orchestrator"]), description="IFR_ORCH_URL")

    # --- phases ---
    eval_test_seed: SecretStr | None = Field(
        None, description="IFR_EVAL_TEST_SEED: the hidden test phase's seed (server only, >= 2**32); unset: none"
    )
    room_types: str = Field("kitchen,bathroom,bedroom,living_room", description="room types of both phases")
    dev_scenes: int = Field(5, ge=1, le=90, description="dev phase: public test-split scenes per room type")
    test_scenes: int = Field(20, ge=1, le=90, description="test phase: hidden scenes per room type")
    final_scenes: int = Field(
        20, ge=0, le=89, description="final phase: hidden scenes per room type after the test phase's (0: none)"
    )
    budgets: str = Field("0.1,0.2", description="budget fractions every scene is played at")
    dev_quota: int = Field(50, ge=0, description="dev submissions per participant and UTC day")
    test_quota: int = Field(3, ge=0, description="test submissions per participant and UTC day")

    # --- the evaluation queue's workers ---
    workers: int = Field(
        4,
        ge=0,
        description="evaluation consumers in this process (the service: 0 = only standalone ones; a standalone "
        "process runs at least one); each mostly waits on a policy server, so several share a core, and one "
        "participant holds at most one of them",
    )
    claim_idle_s: float = Field(
        60.0, gt=0, description="a submission whose worker sent no heartbeat for this long is taken over"
    )
    poll_s: float = Field(1.0, gt=0, description="how long a worker blocks waiting for a submission")

    # --- policy servers (policy_server mode) ---
    policy_call_timeout_s: float = Field(10.0, gt=0, description="one call to a policy server")
    policy_submission_timeout_s: float = Field(1800.0, gt=0, description="evaluation time of one submission")
    policy_max_failed_steps: int = Field(
        20, ge=0, description="malformed answers a submission may give before it fails"
    )
    policy_allowed_networks: str = Field(
        "127.0.0.0/8,::1/128", description="where policy servers may be (CIDRs, comma-separated): loopback by default"
    )

    # --- client mode ---
    client_deadline_s: float = Field(86400.0, gt=0, description="a client-driven submission must be complete by then")
