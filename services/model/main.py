"""The model service app: inference (priors, posteriors), robot sessions, training jobs, model store.

``create_app()`` builds everything but loads nothing; the lifespan opens the store, loads the
promoted version in the background (``/readyz`` is 503 until it is in memory), follows promotions
made by other replicas, and starts the job runner (which first fails jobs orphaned by a restart).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import anyio
from fastapi import FastAPI

from services.common.app import ReadyCheck, ServiceLifespan, create_service_app
from services.common.redis_client import rename_untagged_keys_at_start
from services.common.tasks import cancel_and_wait
from services.model import shipped
from services.model.api import jobs, models, priors, session_socket, sessions
from services.model.api.limits import InferenceLimits
from services.model.config import ModelSettings
from services.model.jobs.records import JobRecords, untagged_job_key
from services.model.jobs.runner import JobRunner
from services.model.scene_source import EnvScenes
from services.model.serving import ModelServing
from services.model.sessions import SessionStore
from services.model.store import ModelStore, net_config_from, random_init_version

log = logging.getLogger("ifr.model")
VERSION = "0.1.0"
KEYS_TAGGED = "ifr:model:keys-tagged"  # set once the job keys named before the hash tags are renamed
NO_MODEL = (
    "the model store has no version: train one (POST /v1/jobs with net_config) and promote it "
    "(POST /v1/models/{version}/promote, admin token), or set IFR_MODEL_SERVE_RANDOM_INIT=true"
)


def initial_version(store: ModelStore, settings: ModelSettings) -> str | None:
    """The promoted version; on a store with none promoted, the shipped model (services/model/shipped,
    installed and promoted, trained=True) when present, else a random init (promoted, trained=False) if
    the settings allow it, else None. A fresh store always keeps a random init (unpromoted beside a
    shipped model): the baseline `ifr demo` and evaluations compare the trained model with."""
    promoted = store.promoted()
    if promoted is not None:
        return promoted
    if shipped.present(settings.shipped_dir):
        assert settings.shipped_dir is not None
        init = _random_init(store, settings)
        served = shipped.install_all(store, settings.shipped_dir)
        log.info("fresh model store: serving the shipped trained models %s (random init %s kept)", served, init)
        return served["default"]
    if not settings.serve_random_init:
        return None
    init = _random_init(store, settings)
    store.promote(init, by="install", why="no trained model: IFR_MODEL_SERVE_RANDOM_INIT")
    log.warning("empty model store: serving random-init version %s (trained: false)", init)
    return init


def _random_init(store: ModelStore, settings: ModelSettings) -> str:
    config = net_config_from(settings.init_preset, dict(settings.init_overrides))
    return random_init_version(store, config, seed=0)[0].version


async def _load_promoted(app: FastAPI, serving: ModelServing, settings: ModelSettings) -> None:
    try:
        version = await anyio.to_thread.run_sync(initial_version, serving.store, settings)
        if version is None:
            app.state.model_problem = NO_MODEL
            return
        await anyio.to_thread.run_sync(serving.load_served)
        routes = {room: m.version for room, m in serving.routes.items()}
        log.info("serving model version %s by default, specialists %s", version, routes or "none")
    except Exception as exc:
        log.exception("could not load a model version")
        app.state.model_problem = f"loading the model failed: {exc.__class__.__name__}: {exc}"


async def _follow_promotions(serving: ModelServing, period_s: float = 2.0) -> None:
    # another replica (or an operator) may promote: pick it up without a restart
    while True:
        await asyncio.sleep(period_s)
        try:
            promoted = await anyio.to_thread.run_sync(serving.store.promoted)
            current = serving.current
            if promoted and current is not None and promoted != current.version:
                serving.current = await serving.model(promoted)
                log.info("now serving %s (promoted elsewhere)", promoted)
            routes = await anyio.to_thread.run_sync(serving.store.routes)
            if routes != {room: m.version for room, m in serving.routes.items()}:
                serving.routes = {room: await serving.model(version) for room, version in routes.items()}
                log.info("now serving specialists %s (promoted elsewhere)", routes)
        except Exception:
            log.exception("checking the promoted version failed")


def _lifespan(settings: ModelSettings) -> ServiceLifespan:
    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        serving = ModelServing(
            ModelStore(settings.store),
            threads=settings.threads,
            max_loaded=settings.loaded_versions,
            cache_entries=settings.feature_cache_entries,
            concurrency=settings.inference_concurrency,
        )
        app.state.serving = serving
        app.state.inference_limits = InferenceLimits.per_minute(
            settings.inference_per_minute, settings.inference_burst, settings.inference_in_flight
        )
        app.state.model_problem = "loading the promoted model version"
        app.state.env_scenes = EnvScenes(settings.env_url, settings.auth_secret.get_secret_value())
        app.state.sessions = SessionStore(app.state.redis, serving, settings.session_ttl_s)
        app.state.jobs = JobRecords(app.state.redis, retention_s=settings.job_retention_s)
        await rename_untagged_keys_at_start(app.state.redis, KEYS_TAGGED, [("ifr:model:job*", untagged_job_key)])
        runner = app.state.job_runner = JobRunner(app.state.jobs, settings)
        tasks = [
            asyncio.create_task(_load_promoted(app, serving, settings)),
            asyncio.create_task(_follow_promotions(serving)),
        ]
        runner.start()
        try:
            yield
        finally:
            for task in tasks:
                await cancel_and_wait(task)  # their errors were logged where they happened
            await runner.shutdown()
            serving.close()
            await app.state.env_scenes.aclose()

    return lifespan


async def _model_check(app: FastAPI) -> str | None:
    return None if app.state.serving.current is not None else app.state.model_problem


async def _env_check(app: FastAPI) -> str | None:
    return await app.state.env_scenes.ready_problem()


def _ready_info(app: FastAPI) -> dict[str, Any]:
    current = app.state.serving.current
    return {"model_version": current.version, "trained": current.trained} if current else {}


def create_app(settings: ModelSettings | None = None) -> FastAPI:
    settings = settings or ModelSettings()  # type: ignore[call-arg]
    checks: dict[str, ReadyCheck] = {"model": _model_check}
    if settings.require_env:
        checks["env"] = _env_check
    app = create_service_app(
        service="model",
        version=VERSION,
        settings=settings,
        description="BR-Prior-Net and SR-Net: scene priors, posteriors, robot sessions, training jobs, "
        "model versions. Arrays travel as JSON typed arrays or, faster, as safetensors "
        "(Accept / Content-Type application/x-safetensors).",
        routers=[priors.router, sessions.router, session_socket.router, jobs.router, models.router],
        ready_checks=checks,
        lifespan=_lifespan(settings),
        ready_info=_ready_info,
    )
    return app
