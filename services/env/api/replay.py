"""``/v1/replay``: a replay stream's records, a page at a time, in stream order (evaluator or admin
only, like ground truth: replay holds the rows that interactions revealed)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Request

from services.common.auth import EvaluatorDep
from services.common.errors import ErrorResponse
from services.common.replay import STREAM_NAME_PATTERN
from services.common.schemas.replay import REPLAY_PAGE_DEFAULT, REPLAY_PAGE_MAX, ReplayPage
from services.env.replay import replay_page

router = APIRouter(prefix="/v1/replay", tags=["replay"])

_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (401, 403, 404, 422)}


@router.get(
    "/{name}",
    response_model=ReplayPage,
    summary="A replay stream's records in stream order, paged (evaluator or admin only)",
    responses=_ERRORS,
)
async def get_replay(
    request: Request,
    _: EvaluatorDep,
    name: Annotated[str, Path(pattern=STREAM_NAME_PATTERN, description="the stream an episode named")],
    limit: Annotated[int, Query(ge=1, le=REPLAY_PAGE_MAX, description="records per page")] = REPLAY_PAGE_DEFAULT,
    page_token: Annotated[
        str | None, Query(description="next_page_token of the previous page (the entry id of its last record)")
    ] = None,
) -> ReplayPage:
    return await replay_page(request.app.state.redis, name, limit=limit, page_token=page_token)
