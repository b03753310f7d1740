"""Orchestrator settings: ``IFR_ORCH_*``, falling back to the shared ``IFR_*`` names."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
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
    run_concurrency: int = Field(
        1, ge=1, description="runs this process drives at once; later ones wait queued (PENDING, with their position)"
    )
