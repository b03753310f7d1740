"""Dependency aliases of the model routers (what the lifespan put on ``app.state``, typed) and the
one place a request's scene becomes an ``EncodedScene``: checked, then taken from the cache or
fetched and encoded."""

from __future__ import annotations

import dataclasses
from typing import Annotated

from fastapi import Depends, Request

from services.common.schemas.models import SceneInput
from services.model.config import ModelSettings
from services.model.jobs.records import JobRecords
from services.model.scene_source import EnvScenes
from services.model.serving import EncodedScene, LoadedModel, ModelServing, SceneArrays, check_scene, content_key
from services.model.sessions import SessionStore


def get_settings(request: Request) -> ModelSettings:
    return request.app.state.settings


def get_serving(request: Request) -> ModelServing:
    return request.app.state.serving


def get_env_scenes(request: Request) -> EnvScenes:
    return request.app.state.env_scenes


def get_sessions(request: Request) -> SessionStore:
    return request.app.state.sessions


def get_jobs(request: Request) -> JobRecords:
    return request.app.state.jobs


SettingsDep = Annotated[ModelSettings, Depends(get_settings)]
ServingDep = Annotated[ModelServing, Depends(get_serving)]
EnvScenesDep = Annotated[EnvScenes, Depends(get_env_scenes)]
SessionsDep = Annotated[SessionStore, Depends(get_sessions)]
JobsDep = Annotated[JobRecords, Depends(get_jobs)]


async def served_model(body: SceneInput, serving: ModelServing, env: EnvScenes) -> tuple[LoadedModel, str]:
    """The model that answers this request and its route (``pinned``, a room type, ``default``): a scene's
    room type comes from the inline scene or from env (looked up only when some room type has a
    specialist)."""
    room_type: str | None = None
    if body.model_version is None and serving.routes:
        if body.scene is not None:
            room_type = body.scene.room_type
        elif body.scene_id is not None:
            room_type = await env.room_type(body.scene_id)
    return await serving.routed(body.model_version, room_type)


async def encoded_scene(
    body: SceneInput, model: LoadedModel, serving: ServingDep, env: EnvScenes, max_objects: int
) -> tuple[EncodedScene, bool]:
    """The request's scene encoded by ``model``; (encoded, reused_from_cache). 422 naming the field
    for a scene the network cannot take, before anything reaches it."""
    if body.scene is not None:
        inline = check_scene(
            SceneArrays(body.scene.points, body.scene.centres, body.scene.scales),
            model.config,
            max_objects,
            "scene",
        )

        async def given() -> SceneArrays:
            return inline

        encoded, reused = await serving.encode(model, content_key(inline.points), given)
        # the cache keys on the clouds only: placement is this request's own
        return dataclasses.replace(encoded, centres=inline.centres, scales=inline.scales), reused

    scene_id = body.scene_id
    assert scene_id is not None

    async def fetched() -> SceneArrays:
        return check_scene(await env.fetch(scene_id), model.config, max_objects, "scene_id")

    return await serving.encode(model, f"env:{scene_id}", fetched)
