"""``/v1/episodes``: create a budgeted episode, act on objects, read the history, close it.

Ownership: an episode belongs to the subject of the token that created it. Another participant gets
**404** ``episode_not_found`` (the same answer as an unknown id, so episode ids cannot be probed);
evaluators and admins reach every episode (``auth.may_access``).

The interaction route is the hot path: one EVALSHA (two when the episode names a replay stream: the
record is appended on the stream's slot, ``services/env/episodes.py``), no response-model serialisation
(the body is assembled from the scene's cached row JSON), the scene and the episode facts from process
caches. A well-formed request on a cached episode is answered by ``fast_lane.InteractionLane`` before
FastAPI routes it, with this module's functions; this route answers every other.
"""

from __future__ import annotations

import json

from fastapi import APIRouter, Response

from services.common.auth import ParticipantDep, Principal, may_access
from services.common.errors import ApiError, ErrorResponse
from services.common.schemas.episodes import (
    Episode,
    EpisodeCreate,
    EpisodeHistory,
    InteractionRequest,
    InteractionResult,
    StateChange,
)
from services.env.api.deps import EpisodesDep, ScenesDep, SettingsDep, load_scene
from services.env.episodes import EpisodeFacts, EpisodeState, EpisodeStore, Outcome, not_found

router = APIRouter(prefix="/v1/episodes", tags=["episodes"])
INTERACTION_PATH = "/v1/episodes/{episode_id}/interactions"  # also served by fast_lane.InteractionLane


def _errors(*codes: int) -> dict[int | str, dict]:
    return {code: {"model": ErrorResponse} for code in (401, *codes)}


async def _owned(episodes: EpisodeStore, principal: Principal, episode_id: str) -> EpisodeFacts:
    facts = await episodes.facts(episode_id)
    if facts is None or not may_access(principal, facts.owner):
        raise not_found(episode_id)
    return facts


@router.post(
    "",
    status_code=201,
    response_model=Episode,
    summary="Start an episode on a scene with a budget",
    responses=_errors(403, 404, 422, 429),
)
async def create_episode(
    body: EpisodeCreate,
    principal: ParticipantDep,
    scenes: ScenesDep,
    episodes: EpisodesDep,
    settings: SettingsDep,
) -> Episode:
    if body.replay_stream is not None and not principal.has("evaluator"):
        raise ApiError(403, "insufficient_scope", "naming a replay stream needs the 'evaluator' scope")
    if body.owner is not None and not principal.has("evaluator"):
        raise ApiError(403, "insufficient_scope", "opening an episode for another subject needs the 'evaluator' scope")
    if scenes.is_hidden(body.scene_id) and not principal.has("evaluator"):
        # one episode per task, with the phase's budget: a participant opening its own could spend
        # several budgets on one hidden scene
        raise ApiError(
            403,
            "hidden_scene",
            "episodes on hidden test scenes are opened by the evaluator for a submission: "
            "POST /v1/submissions/{id}/tasks/{task}/episode on the evaluator service",
        )
    loaded = await load_scene(scenes, body.scene_id, principal)
    budget = body.resolve_budget(loaded.num_objects)
    if settings.max_budget is not None and budget > settings.max_budget:
        raise ApiError(422, "budget_too_large", f"budget {budget} exceeds this service's {settings.max_budget}")
    facts = await episodes.create(
        scene_id=body.scene_id,
        owner=body.owner or principal.subject,
        num_objects=loaded.num_objects,
        budget=budget,
        replay_stream=body.replay_stream,
        replay_tags=body.replay_tags,
    )
    return _episode(facts, "open", 0, episodes.idle_ttl_s)


@router.post(
    INTERACTION_PATH.removeprefix(router.prefix),
    response_model=InteractionResult,
    summary="Act on one object: which objects changed state, the budget left, truncated",
    responses=_errors(404, 409),
)
async def interact(
    episode_id: str,
    body: InteractionRequest,
    principal: ParticipantDep,
    scenes: ScenesDep,
    episodes: EpisodesDep,
) -> Response:
    facts = await _owned(episodes, principal, episode_id)
    object_id = body.object_id
    if object_id >= facts.num_objects:
        raise ApiError(
            422,
            "unknown_object",
            f"object_id {object_id} is not in scene {facts.scene_id} (ids 0..{facts.num_objects - 1})",
        )
    loaded = await load_scene(scenes, facts.scene_id, principal)
    changed_json, changed_ids = loaded.row(object_id)
    outcome = await episodes.interact(facts, object_id, changed_json, changed_ids)
    return Response(result_json(episode_id, object_id, outcome), media_type="application/json")


def result_json(episode_id: str, object_id: int, outcome: Outcome) -> str:
    """``InteractionResult`` as JSON text, by hand: ids are UUIDs and ints, ``changed`` is already JSON."""
    flag = {True: "true", False: "false"}
    return (
        f'{{"episode_id":"{episode_id}","object_id":{object_id},"step":{outcome.step},'
        f'"changed":{outcome.changed_json},"repeated":{flag[outcome.repeated]},'
        f'"budget_left":{outcome.budget_left},"truncated":{flag[outcome.budget_left == 0]},'
        '"lastActionSuccess":true,"errorMessage":""}'
    )


@router.get(
    "/{episode_id}",
    response_model=EpisodeHistory,
    summary="An episode and its history",
    responses=_errors(404),
)
async def get_episode(episode_id: str, principal: ParticipantDep, episodes: EpisodesDep) -> EpisodeHistory:
    state = await episodes.state(episode_id)
    if state is None or not may_access(principal, state.facts.owner):
        raise not_found(episode_id)
    return _history(state, episodes.idle_ttl_s)


@router.delete(
    "/{episode_id}",
    response_model=Episode,
    summary="Close an episode (idempotent)",
    responses=_errors(404),
)
async def close_episode(episode_id: str, principal: ParticipantDep, episodes: EpisodesDep) -> Episode:
    await _owned(episodes, principal, episode_id)
    state = await episodes.state(episode_id) if await episodes.close(episode_id) else None
    if state is None:
        raise not_found(episode_id)
    return _episode(state.facts, state.status, state.spent, episodes.idle_ttl_s)


def _episode(facts: EpisodeFacts, status: str, spent: int, ttl: int) -> Episode:
    return Episode(
        episode_id=facts.episode_id,
        scene_id=facts.scene_id,
        owner=facts.owner,
        num_objects=facts.num_objects,
        budget=facts.budget,
        budget_left=facts.budget - spent,
        status="open" if status == "open" else "closed",
        replay_stream=facts.replay_stream,
        created_at=facts.created_at,
        idle_ttl_s=ttl,
    )


def _history(state: EpisodeState, ttl: int) -> EpisodeHistory:
    facts = state.facts
    interactions = []
    for object_id, (step, changed) in sorted(state.observations.items(), key=lambda kv: kv[1][0]):
        left = facts.budget - step - 1
        interactions.append(
            InteractionResult(
                episode_id=facts.episode_id,
                object_id=object_id,
                step=step,
                changed=[StateChange.model_validate(c) for c in json.loads(changed)],
                repeated=False,
                budget_left=left,
                truncated=left == 0,
            )
        )
    episode = _episode(facts, state.status, state.spent, ttl)
    return EpisodeHistory(**episode.model_dump(), interactions=interactions)
