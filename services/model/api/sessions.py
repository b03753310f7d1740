"""Robot sessions: create with a scene, post what each interaction changed, read the graph."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from services.common.auth import ParticipantDep, Principal
from services.common.errors import ErrorResponse
from services.common.negotiation import BINARY_RESPONSE_DOC, body_doc, parse_body, respond
from services.common.schemas.models import Observation, SessionCreate, SessionState
from services.model.api.deps import EnvScenesDep, ServingDep, SessionsDep, SettingsDep, encoded_scene, served_model
from services.model.api.limits import InferenceDep
from services.model.scene_source import EnvScenes
from services.model.serving import ModelServing
from services.model.sessions import SessionStore

router = APIRouter(prefix="/v1/sessions", tags=["sessions"])
_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (401, 404, 409, 413, 422, 429, 503)}
_DOC = {**BINARY_RESPONSE_DOC, **_ERRORS}


@router.post(
    "",
    status_code=201,
    response_model=SessionState,
    responses=_DOC,
    openapi_extra=body_doc(SessionCreate),
    summary="Start a session: the prior graph, the object to act on first, whether to stop",
)
async def create_session(
    request: Request,
    principal: InferenceDep,
    serving: ServingDep,
    env: EnvScenesDep,
    sessions: SessionsDep,
    settings: SettingsDep,
) -> Response:
    body = await parse_body(request, SessionCreate)
    state = await start_session(body, principal, serving, env, sessions, settings.max_objects)
    return respond(request, state, status_code=201)


async def start_session(
    body: SessionCreate,
    principal: Principal,
    serving: ModelServing,
    env: EnvScenes,
    sessions: SessionStore,
    max_objects: int,
) -> SessionState:
    """A new session on the model that answers ``body``'s scene: its prior and first decision (the REST
    route's and the websocket's)."""
    model, route = await served_model(body, serving, env)
    scene, _ = await encoded_scene(body, model, serving, env, max_objects)
    prior = await serving.scene_prior(model, scene)
    return await sessions.create(
        principal,
        model,
        scene,
        prior,
        route=route,
        rule=model.rule if body.rule == "auto" else body.rule,
        budget_spec=body.budget_spec(),
        stop_threshold=body.stop_threshold,
        tau=body.tau,
    )


@router.post(
    "/{session_id}/observations",
    response_model=SessionState,
    responses=_DOC,
    openapi_extra=body_doc(Observation),
    summary="Report what acting on an object changed: the posterior, the next object, whether to stop",
)
async def observe(request: Request, session_id: str, principal: InferenceDep, sessions: SessionsDep) -> Response:
    body = await parse_body(request, Observation)
    return respond(request, await sessions.observe(session_id, principal, body))


@router.get("/{session_id}", response_model=SessionState, responses=_DOC, summary="The session's current graph")
async def get_session(request: Request, session_id: str, principal: ParticipantDep, sessions: SessionsDep) -> Response:
    return respond(request, await sessions.get(session_id, principal))


@router.delete("/{session_id}", status_code=204, responses=_ERRORS, summary="End a session")
async def delete_session(session_id: str, principal: ParticipantDep, sessions: SessionsDep) -> Response:
    await sessions.delete(session_id, principal)
    return Response(status_code=204)
