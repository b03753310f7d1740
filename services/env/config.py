"""The environment service's settings: ``IFR_ENV_*`` variables, falling back to the shared ``IFR_*``
(so ``IFR_DATA_DIR`` and ``IFR_REDIS_URL`` serve every service). No secret has a default."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, SecretStr
from pydantic_settings import SettingsConfigDict

from services.common.replay import REPLAY_MAX_RECORDS
from services.common.settings import DEFAULT_PORTS, ServiceSettings
from services.env.benchmark.store import default_data_dir


class EnvSettings(ServiceSettings):
    model_config = SettingsConfigDict(env_prefix="IFR_ENV_", extra="ignore")

    port: int = DEFAULT_PORTS["env"]
    data_dir: Path = Field(default_factory=default_data_dir, description="benchmark cache directory")
    benchmark_seed: int = Field(default=0, description="seed of the benchmark the store serves")
    episode_idle_ttl_s: int = Field(default=3600, ge=1, description="an unused episode expires after this")
    max_budget: int | None = Field(
        default=None, ge=0, description="refuse episodes whose budget exceeds this (None: only N caps it)"
    )
    replay_max_records: int = Field(
        default=REPLAY_MAX_RECORDS, ge=1, description="retention of each replay stream: about its newest N records"
    )
    scene_cache_size: int = Field(default=32, ge=1, description="loaded scenes kept in process (LRU)")
    scene_builds_per_hour: float = Field(
        default=60.0, ge=0, description="scenes not built yet that requests may make this service build "
        "(a burst of 10 at most); 0: serve only what `ifr data generate` built"
    )
    max_page_size: int = Field(default=500, ge=1)
    eval_test_seed: SecretStr | None = Field(
        default=None, description="IFR_EVAL_TEST_SEED: the seed of the hidden test phase's scenes (server only; "
        ">= 2**32); unset: no hidden scenes"
    )
