"""Settings base: every value comes from the environment with a per-service prefix
(``IFR_ENV_``, ``IFR_MODEL_``, ``IFR_ORCH_``, ``IFR_EVALUATOR_``), falling back to the system-wide ``IFR_``
name, so ``IFR_REDIS_URL`` serves all four while ``IFR_MODEL_REDIS_URL`` overrides it for one.
Secrets (Redis password in the URL, the token secret) have no defaults."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, EnvSettingsSource, PydanticBaseSettingsSource, SettingsConfigDict

DEFAULT_PORTS = {"env": 8001, "model": 8002, "orchestrator": 8003, "evaluator": 8004}


class ServiceSettings(BaseSettings):
    model_config = SettingsConfigDict(extra="ignore")

    host: str = "127.0.0.1"
    port: int = 0
    redis_url: SecretStr = Field(description="redis://:PASSWORD@HOST:PORT/DB; required, no default")
    auth_secret: SecretStr = Field(min_length=16, description="HMAC key of the access tokens; required")
    log_level: str = "INFO"
    log_file: Path | None = Field(None, description="JSON log lines go here, rotated at 16 MB (None: stderr)")
    max_body_bytes: int = 64 * 1024 * 1024

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        # earlier sources win: explicit arguments, then IFR_<SERVICE>_*, then the shared IFR_*
        shared = EnvSettingsSource(settings_cls, env_prefix="IFR_", case_sensitive=False)
        return init_settings, env_settings, shared, file_secret_settings


def service_url(host: str, port: int) -> str:
    shown = "127.0.0.1" if host in {"0.0.0.0", "::"} else host
    return f"http://{shown}:{port}"
