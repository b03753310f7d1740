"""The leaderboard, public like EvalAI's: ``GET /v1/leaderboard?phase=`` (JSON), ``GET /leaderboard``
(the HTML page), and per submission its per-room breakdown (``/v1/leaderboard/{id}``,
``/leaderboard/{id}``). Only finished submissions appear, with their scores and nothing else of them."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from fastapi.responses import HTMLResponse

from services.common.errors import ApiError, ErrorResponse
from services.common.schemas.submissions import Leaderboard, LeaderboardEntry, PhaseName
from services.evaluator import leaderboard
from services.evaluator.api.submissions import ContextDep
from services.evaluator.context import SubmissionsContext

router = APIRouter(tags=["leaderboard"])
_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (404, 422)}
SortQuery = Annotated[str | None, Query(max_length=32, description="a column: 'f1@0.2' (default), 'name', ...")]
OrderQuery = Annotated[Literal["asc", "desc"] | None, Query(description="default: best first")]


async def _board(ctx: SubmissionsContext, phase: str, sort: str | None, order: str | None) -> Leaderboard:
    return leaderboard.build(ctx.phase(phase), await ctx.store.finished(phase), sort, order)


async def _entry(ctx: SubmissionsContext, submission_id: str) -> LeaderboardEntry:
    submission = await ctx.store.get(submission_id)
    if submission is None or submission.status != "finished":
        raise ApiError(404, "submission_not_found", f"no finished submission {submission_id!r}")
    board = await _board(ctx, submission.phase, None, None)
    entry = next((e for e in board.items if e.submission_id == submission_id), None)
    if entry is None:  # finished a moment ago: on the board at the next read
        raise ApiError(404, "submission_not_found", f"submission {submission_id!r} is not on the leaderboard yet")
    return entry


@router.get("/v1/leaderboard", response_model=Leaderboard, summary="A phase's ranking (JSON)", responses=_ERRORS)
async def get_leaderboard(
    ctx: ContextDep, phase: PhaseName = "dev", sort: SortQuery = None, order: OrderQuery = None
) -> Leaderboard:
    return await _board(ctx, phase, sort, order)


@router.get(
    "/v1/leaderboard/{submission_id}",
    response_model=LeaderboardEntry,
    summary="One entry with its per-room breakdown",
    responses=_ERRORS,
)
async def get_entry(submission_id: str, ctx: ContextDep) -> LeaderboardEntry:
    return await _entry(ctx, submission_id)


@router.get("/leaderboard", response_class=HTMLResponse, summary="The leaderboard page (HTML)", responses=_ERRORS)
async def leaderboard_page(
    ctx: ContextDep, phase: PhaseName = "dev", sort: SortQuery = None, order: OrderQuery = None
) -> HTMLResponse:
    board = await _board(ctx, phase, sort, order)
    return _html(leaderboard.render_board(board, list(ctx.phases)))


@router.get(
    "/leaderboard/{submission_id}",
    response_class=HTMLResponse,
    summary="A submission's per-room page",
    responses=_ERRORS,
)
async def breakdown_page(submission_id: str, ctx: ContextDep) -> HTMLResponse:
    entry = await _entry(ctx, submission_id)
    submission = await ctx.store.get(submission_id)
    assert submission is not None
    return _html(leaderboard.render_breakdown(entry, submission.phase))


def _html(text: str) -> HTMLResponse:
    return HTMLResponse(
        text,
        headers={
            "Content-Security-Policy": leaderboard.CONTENT_SECURITY_POLICY,
            "X-Content-Type-Options": "nosniff",
            "Referrer-Policy": "no-referrer",
        },
    )
