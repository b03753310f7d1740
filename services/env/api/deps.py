"""Dependency aliases of the env routers: what the lifespan put on ``app.state``, typed.

The getters are ``async def`` on purpose: FastAPI runs a plain ``def`` dependency in the thread pool,
which costs more than the whole interaction."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from starlette.concurrency import run_in_threadpool

from services.common.auth import Principal
from services.common.errors import ApiError
from services.env.config import EnvSettings
from services.env.episodes import EpisodeStore
from services.env.scenes import LoadedScene, SceneCache


async def get_settings(request: Request) -> EnvSettings:
    return request.app.state.settings


async def get_scenes(request: Request) -> SceneCache:
    return request.app.state.scenes


async def get_episodes(request: Request) -> EpisodeStore:
    return request.app.state.episodes


SettingsDep = Annotated[EnvSettings, Depends(get_settings)]
ScenesDep = Annotated[SceneCache, Depends(get_scenes)]
EpisodesDep = Annotated[EpisodeStore, Depends(get_episodes)]


async def load_scene(scenes: SceneCache, scene_id: str, principal: Principal) -> LoadedScene:
    """The scene from the cache; on a miss it is read (or generated) in a worker thread. 404 if unknown.
    Only participants' requests count against the build limit: evaluators and admins (the orchestrator,
    evaluations, the model service) are trusted to need the scenes they ask for."""
    loaded = scenes.get(scene_id)
    if loaded is not None:
        return loaded
    try:
        return await run_in_threadpool(scenes.load, scene_id, not principal.has("evaluator"))
    except KeyError:
        raise ApiError.for_field(404, "scene_not_found", "scene_id", f"no scene {scene_id!r}") from None
