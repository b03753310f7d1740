"""Settings of the model service: ``IFR_MODEL_*`` first, then the shared ``IFR_*`` names.

A fresh install (a model store with no promoted version) serves the shipped trained model
(``shipped_dir``, see services/model/shipped.py) when the repository has one; otherwise a randomly
initialised version, saved into the store, promoted and marked ``trained: false`` everywhere it is
reported, unless ``serve_random_init`` is off: then /readyz stays 503 and says how to train and
promote a version.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field
from pydantic_settings import SettingsConfigDict

from services.common.settings import DEFAULT_PORTS, ServiceSettings


class ModelSettings(ServiceSettings):
    model_config = SettingsConfigDict(env_prefix="IFR_MODEL_", extra="ignore")

    port: int = DEFAULT_PORTS["model"]
    env_url: str = Field("http://127.0.0.1:8001", description="base URL of the env service (IFR_ENV_URL applies)")
    require_env: bool = Field(True, description="count the env service in /readyz")
    store: Path = Field(Path("var/models"), description="versioned checkpoint store dir (IFR_MODEL_STORE)")
    max_objects: int = Field(128, ge=1, description="most objects a scene may have")
    threads: int | None = Field(None, ge=1, description="torch intra-op threads (None: torch's default)")
    inference_concurrency: int = Field(1, ge=1, description="encoder passes allowed at once")
    inference_per_minute: float = Field(
        120.0, ge=0, description="inference requests (priors, posteriors, session steps) a token may make per minute"
    )
    inference_burst: int = Field(20, ge=1, description="requests a token may make at once above that rate")
    inference_in_flight: int = Field(2, ge=1, description="inference requests of one token running at a time")
    session_ttl_s: int = Field(3600, ge=1, description="idle time after which a robot session expires")
    feature_cache_entries: int = Field(512, ge=0, description="(version, scene) encodings kept in memory")
    loaded_versions: int = Field(3, ge=1, description="model versions kept in memory (sessions pin theirs)")
    shipped_dir: Path | None = Field(
        Path(__file__).resolve().parent / "shipped", description="the shipped trained model; None: never use it"
    )
    serve_random_init: bool = Field(True, description="on an empty store, serve a random-init version")
    init_preset: Literal["cpu", "paper", "tiny"] = Field("cpu", description="NetConfig of that random init")
    init_overrides: dict[str, Any] = Field(default_factory=dict, description="NetConfig fields to change")
    job_threads: int | None = Field(None, ge=1, description="torch threads of a training worker")
    job_spin_wait: bool = Field(
        True,
        description="a training worker's OpenMP threads spin a while between ops before they sleep "
        "(OMP_WAIT_POLICY=ACTIVE, GOMP_SPINCOUNT=10M); False: they sleep at once (PASSIVE)",
    )
    job_heartbeat_ttl_s: float = Field(
        10.0, gt=0, description="a RUNNING job whose runner is silent this long is failed as orphaned"
    )
    job_retention_s: float = Field(
        30 * 86400, gt=0, description="a finished job's record and logs are kept this long, then expire"
    )
    job_stop_grace_s: float = Field(20.0, gt=0, description="time a stopped worker gets before SIGKILL")
