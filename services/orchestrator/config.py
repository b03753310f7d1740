"""Orchestrator settings: ``IFR_ORCH_*``, falling back to the shared ``IFR_*`` names."""

from __future__ import annotations

from pydantic_settings import SettingsConfigDict

from services.common.settings import DEFAULT_PORTS, ServiceSettings


class OrchestratorSettings(ServiceSettings):
    model_config = SettingsConfigDict(env_prefix="IFR_ORCH_", extra="ignore")

    port: int = DEFAULT_PORTS["orchestrator"]
    env_url: str = "http://127.0.0.1:8001"
    model_url: str = "http://127.0.0.1:8002"
