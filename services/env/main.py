"""Builds the environment service: scenes, budgeted episodes (state in Redis), hidden ground truth,
replay read back a page at a time.

Nothing is opened at import time: the lifespan opens the benchmark store (and the common factory
opens Redis); /readyz stays 503 until both answer.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from starlette.concurrency import run_in_threadpool

from services.common.app import create_service_app
from services.common.hidden_scenes import hidden_seed
from services.common.limits import RateLimit
from services.common.redis_client import rename_untagged_keys_at_start
from services.common.replay import untagged_stream_name
from services.common.schemas.benchmark import BenchmarkInfo
from services.env.api import episodes, replay, scenes
from services.env.api.fast_lane import InteractionLane
from services.env.benchmark.store import BENCHMARK_VERSION, BenchmarkStore
from services.env.config import EnvSettings
from services.env.episodes import EpisodeStore
from services.env.hidden import HiddenScenes
from services.env.scenes import SceneCache

VERSION = "0.1.0"
KEYS_TAGGED = "ifr:env:keys-tagged"  # set once the replay streams named before the hash tags are renamed
DESCRIPTION = (
    "Serves the IFR-Explore benchmark: what an agent may see of a scene, budgeted interaction "
    "episodes whose state lives in Redis, and (to evaluators only) the ground truth and the replay streams "
    "the episodes wrote. /readyz names the benchmark served (its version and seed). An episode belongs "
    "to the subject of the token that created it: another participant gets 404, as for an unknown id. "
    "Scenes come as JSON by default, as application/x-safetensors with '?format=binary' or that Accept."
)


async def _benchmark_ready(app: FastAPI) -> str | None:
    if getattr(app.state, "scenes", None) is None:
        return "benchmark store not open yet"
    return None


def _ready_info(app: FastAPI) -> dict[str, Any]:
    """Which benchmark this service serves (``schemas.benchmark.BenchmarkInfo``): how a client learns
    the benchmark version without importing env's code."""
    settings: EnvSettings = app.state.settings
    info = BenchmarkInfo(
        benchmark_version=BENCHMARK_VERSION, benchmark_seed=settings.benchmark_seed, data_dir=str(settings.data_dir)
    )
    return info.model_dump()


def create_app(settings: EnvSettings | None = None) -> FastAPI:
    settings = settings or EnvSettings()  # type: ignore[call-arg]  # required values come from the env
    seed = hidden_seed(settings.eval_test_seed)  # a bad seed stops the service before it serves anything

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = await run_in_threadpool(BenchmarkStore, settings.data_dir, settings.benchmark_seed)
        await rename_untagged_keys_at_start(app.state.redis, KEYS_TAGGED, [("ifr:replay:*", untagged_stream_name)])
        app.state.episodes = EpisodeStore(
            app.state.redis, settings.episode_idle_ttl_s, replay_max_records=settings.replay_max_records
        )
        builds = RateLimit(settings.scene_builds_per_hour / 3600, burst=10, what="scene builds")
        hidden = HiddenScenes(settings.data_dir, seed) if seed is not None else None
        app.state.scenes = SceneCache(store, settings.scene_cache_size, build_limit=builds, hidden=hidden)
        try:
            yield
        finally:
            app.state.scenes = None

    return create_service_app(
        service="env",
        version=VERSION,
        settings=settings,
        description=DESCRIPTION,
        routers=[scenes.router, episodes.router, replay.router],
        ready_checks={"benchmark": _benchmark_ready},
        lifespan=lifespan,
        ready_info=_ready_info,
        inner_middleware=[InteractionLane],
    )
