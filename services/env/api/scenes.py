"""``/v1/scenes``: the listing, the agent's view of a scene (JSON or binary) and, for evaluators only,
its ground truth. The view route must never return a category, a state or a relation."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from starlette.concurrency import run_in_threadpool

from services.common.auth import EvaluatorDep, ParticipantDep
from services.common.errors import ApiError, ErrorResponse
from services.common.negotiation import BINARY_RESPONSE_DOC, respond
from services.common.schemas.scenes import GroundTruth, RoomType, ScenePage, SceneSummary, SceneView, Split
from services.env.api.deps import ScenesDep, SettingsDep, load_scene
from services.env.scenes import ground_truth

router = APIRouter(prefix="/v1/scenes", tags=["scenes"])

_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (401, 404, 429)}  # 429: build limit
_FORMAT = Query(
    default="json",
    pattern="^(json|binary)$",
    description="'binary' answers application/x-safetensors, like 'Accept: application/x-safetensors'",
)


@router.get("", response_model=ScenePage, summary="List scenes", responses={401: {"model": ErrorResponse}})
async def list_scenes(
    _: ParticipantDep,
    scenes: ScenesDep,
    settings: SettingsDep,
    split: Split | None = None,
    room_type: RoomType | None = None,
    limit: Annotated[int, Query(ge=1, description="page size (at most the service's max_page_size)")] = 50,
    page_token: Annotated[str | None, Query(description="next_page_token of the previous page")] = None,
) -> ScenePage:
    limit = min(limit, settings.max_page_size)
    ordered = await run_in_threadpool(scenes.summaries, room_type, split)
    # the token is the last scene id of the previous page: pages stay consistent if scenes are added
    if page_token is not None:
        if not any(s.scene_id == page_token for s in ordered):  # a made-up token is no empty page
            raise ApiError.for_field(422, "validation_error", "page_token", "not a token this listing gave")
        ordered = [s for s in ordered if s.scene_id > page_token]
    page = ordered[:limit]
    items = [
        SceneSummary(scene_id=s.scene_id, room_type=s.room_type, split=s.split, num_objects=s.num_objects) for s in page
    ]
    next_token = page[-1].scene_id if len(ordered) > limit else None
    return ScenePage(items=items, next_page_token=next_token)


@router.get(
    "/{scene_id}",
    response_model=SceneView,
    summary="What an agent may see of a scene: ids, point clouds, centres, scales",
    responses={**BINARY_RESPONSE_DOC, **_ERRORS},
)
async def get_scene(
    request: Request, principal: ParticipantDep, scenes: ScenesDep, scene_id: str, format: str = _FORMAT
) -> Response:
    loaded = await load_scene(scenes, scene_id, principal)
    return respond(request, loaded.view())


@router.get(
    "/{scene_id}/ground-truth",
    response_model=GroundTruth,
    summary="Categories, initial states and relations with their kinds (evaluator or admin only)",
    responses={**BINARY_RESPONSE_DOC, **_ERRORS, 403: {"model": ErrorResponse}},
)
async def get_ground_truth(
    request: Request, principal: EvaluatorDep, scenes: ScenesDep, scene_id: str, format: str = _FORMAT
) -> Response:
    loaded = await load_scene(scenes, scene_id, principal)
    return respond(request, ground_truth(loaded.scene))
