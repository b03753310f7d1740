"""``/v1/phases``, ``/v1/submissions``: remote evaluation of submitted policies (EvalAI's vocabulary).

- ``policy_server`` mode: the body names the policy server's URL (an allowed address, checked here and
  again when the evaluation starts); the server must pass a handshake first (``policy_client.handshake``:
  its metadata), so a policy that can never be played is refused before the quota is charged; the
  record and its queue entry are written before the 202; the evaluation workers play it
  (services/evaluator/worker.py).
- ``client`` mode: the answer (201) lists the tasks; per task the client opens the episode
  (``.../tasks/{k}/episode``), interacts with the env service using its own token, and posts the graph
  (``.../tasks/{k}/prediction``).

A participant sees its own submissions only (another's is a 404, like an unknown id); evaluators and
admins see all. Scores appear when a submission has finished, never per task.
"""

from __future__ import annotations

import math
import time
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request, Response

from services.common.auth import AdminDep, ParticipantDep, Principal, may_access
from services.common.errors import ApiError, ErrorDetail, ErrorResponse
from services.common.limits import TooManyRequests
from services.common.schemas.episodes import Episode
from services.common.schemas.submissions import (
    FinalRun,
    PhaseList,
    PredictionAccepted,
    PredictionCreate,
    Submission,
    SubmissionCreate,
    SubmissionPage,
)
from services.evaluator import client_mode, leaderboard
from services.evaluator.addresses import AddressRefused
from services.evaluator.context import SubmissionsContext
from services.evaluator.final import final_submission, finalists
from services.evaluator.phases import phase_tasks
from services.evaluator.policy_client import PolicyTimeout, PolicyUnreachable, handshake
from services.evaluator.records import QuotaExceeded, new_submission_id, utc_day

router = APIRouter(prefix="/v1", tags=["submissions"])
_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (401, 403, 404, 409, 422)}


def get_context(request: Request) -> SubmissionsContext:
    return request.app.state.submissions


ContextDep = Annotated[SubmissionsContext, Depends(get_context)]


class QuotaError(TooManyRequests):
    def __init__(self, exceeded: QuotaExceeded, phase: str) -> None:
        reset = exceeded.resets_at.strftime("%Y-%m-%dT%H:%M:%SZ")
        super().__init__(
            f"the {phase} phase allows {exceeded.limit} submissions per participant and UTC day; "
            f"the quota resets at {reset}",
            max(1.0, exceeded.resets_at.timestamp() - time.time()),
        )
        self.code = "quota_exceeded"
        self.reset = reset
        self.details = [ErrorDetail(field="phase", message=f"quota of {exceeded.limit} per day; resets at {reset}")]

    @property
    def headers(self) -> dict[str, str]:
        return {**super().headers, "X-Quota-Reset": self.reset}


def public(submission: Submission) -> Submission:
    """What the owner sees: a policy server's tasks stay server-side (no hidden scene id leaves it)."""
    if submission.mode == "policy_server":
        return submission.model_copy(update={"tasks": []})
    return submission


async def _owned(ctx: SubmissionsContext, principal: Principal, submission_id: str) -> Submission:
    submission = await ctx.store.hydrated(submission_id)
    if submission is None or not may_access(principal, submission.owner):
        raise ApiError(404, "submission_not_found", f"no submission {submission_id!r}")
    return submission


@router.get("/phases", response_model=PhaseList, summary="The phases, their scenes per room type, budgets, quotas")
async def list_phases(_: ParticipantDep, ctx: ContextDep) -> PhaseList:
    return PhaseList(items=[p.public() for p in ctx.phases.values()])


@router.post(
    "/submissions",
    status_code=202,
    response_model=Submission,
    summary="Submit a policy server (202, evaluated by the workers) or start a client-driven submission (201)",
    responses={
        **_ERRORS,
        200: {"model": Submission, "description": "a known client-chosen submission_id: that submission"},
        201: {"model": Submission, "description": "client mode: the submission and its tasks"},
        429: {"model": ErrorResponse, "description": "over the daily quota (Retry-After, X-Quota-Reset)"},
    },
)
async def create_submission(
    body: SubmissionCreate, principal: ParticipantDep, ctx: ContextDep, response: Response
) -> Submission:
    phase = ctx.phase(body.phase)
    if not phase.available:
        raise ApiError(409, "phase_unavailable", f"the {body.phase} phase is not configured on this server")
    if phase.by_invitation:
        message = "nobody submits to the final phase: the test board's top participants are re-run there"
        raise ApiError.for_field(403, "final_by_invitation", "phase", message)
    policy_info = None
    if body.policy_url is not None:
        try:
            target = await ctx.allowed.check(body.policy_url)
        except AddressRefused as exc:
            raise ApiError.for_field(422, "policy_url_not_allowed", "policy_url", str(exc)) from None
        try:  # before anything is charged to the quota: the server answers, and says what it is
            policy_info = await handshake(target, ctx.call_timeout_s)
        except (PolicyUnreachable, PolicyTimeout) as exc:
            message = f"the handshake failed: {exc}; nothing was charged to your quota"
            raise ApiError.for_field(422, "policy_handshake_failed", "policy_url", message) from None
    now = time.time()
    tasks = await phase_tasks(phase, ctx.env)
    submission = Submission(
        submission_id=new_submission_id(principal.subject, body.submission_id),
        owner=principal.subject,
        name=body.name,
        phase=body.phase,
        mode=body.mode,
        policy_url=body.policy_url,
        policy_info=policy_info,
        encoding=body.encoding,
        status="submitted",
        created_at=now,
        tasks_total=len(tasks),
        tasks=tasks,
        quota_day=utc_day(now),
        deadline_at=now + ctx.client_deadline_s if body.mode == "client" else None,
    )
    quota = None if principal.has("evaluator") else phase.daily_quota
    try:
        stored, created = await ctx.store.create(submission, quota, enqueue=body.mode == "policy_server")
    except QuotaExceeded as exc:
        raise QuotaError(exc, body.phase) from None
    if not created:
        if stored.owner != principal.subject:  # cannot happen: ids live in their owner's namespace
            raise ApiError(409, "submission_id_taken", "choose another submission_id")
        response.status_code = 200
    elif body.mode == "client":
        response.status_code = 201
    return public(stored)


@router.post(
    "/phases/final/run",
    response_model=SubmissionPage,
    summary="Admin: re-run the test board's top K participants' best submissions on the final phase's scenes",
    responses=_ERRORS,
)
async def run_final(body: FinalRun, _: AdminDep, ctx: ContextDep) -> SubmissionPage:
    final, test = ctx.phase("final"), ctx.phase("test")
    if not final.available:
        raise ApiError(409, "phase_unavailable", "the final phase needs the hidden seed (IFR_EVAL_TEST_SEED)")
    board = leaderboard.build(test, await ctx.store.finished("test"), None, None)
    chosen = finalists(board, {s.submission_id: s for s in await ctx.store.finished("test")}, body.top_k)
    tasks = await phase_tasks(final, ctx.env)
    items = [await ctx.store.create(final_submission(s, tasks, time.time()), None, enqueue=True) for s in chosen]
    return SubmissionPage(items=[public(await _with_queue(ctx, stored)) for stored, _ in items])


@router.get("/submissions", response_model=SubmissionPage, summary="Your submissions, newest first", responses=_ERRORS)
async def list_submissions(
    principal: ParticipantDep,
    ctx: ContextDep,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    page_token: Annotated[str | None, Query(max_length=32, description="next_page_token of the previous page")] = None,
) -> SubmissionPage:
    if page_token is not None:
        try:
            if not math.isfinite(float(page_token)):
                raise ValueError
        except ValueError:
            raise ApiError.for_field(422, "validation_error", "page_token", "not a token this API gave") from None
    owner = None if principal.has("evaluator") else principal.subject
    try:
        items, token = await ctx.store.page(owner, limit, page_token)
    except ValueError as exc:
        raise ApiError.for_field(422, "validation_error", "page_token", str(exc)) from None
    return SubmissionPage(items=[public(await _with_queue(ctx, s)) for s in items], next_page_token=token)


async def _with_queue(ctx: SubmissionsContext, submission: Submission) -> Submission:
    """``queue_ahead`` while it waits for a worker, ``cancel_requested`` while a cancel is pending."""
    if submission.mode != "policy_server" or submission.status not in ("submitted", "running"):
        return submission
    if submission.status == "submitted":
        return submission.model_copy(update={"queue_ahead": await ctx.store.queue_ahead(submission.submission_id)})
    return submission.model_copy(
        update={"cancel_requested": await ctx.store.cancel_requested(submission.submission_id)}
    )


@router.get("/submissions/{submission_id}", response_model=Submission, summary="A submission", responses=_ERRORS)
async def get_submission(submission_id: str, principal: ParticipantDep, ctx: ContextDep) -> Submission:
    return public(await _with_queue(ctx, await _owned(ctx, principal, submission_id)))


@router.post(
    "/submissions/{submission_id}/cancel",
    response_model=Submission,
    summary="Cancel your submission: a queued one ends at once with its quota slot given back; a running one "
    "ends at its next task (the slot kept: it has seen hidden scenes)",
    responses=_ERRORS,
)
async def cancel_submission(submission_id: str, principal: ParticipantDep, ctx: ContextDep) -> Submission:
    await _owned(ctx, principal, submission_id)
    outcome = await ctx.store.cancel(submission_id, time.time())
    if outcome == "missing":
        raise ApiError(404, "submission_not_found", f"no submission {submission_id!r}")
    submission = await _owned(ctx, principal, submission_id)
    if outcome == "ended" and submission.status != "cancelled":
        raise ApiError(409, "submission_ended", f"submission {submission_id} has already ended: {submission.status}")
    return public(await _with_queue(ctx, submission))


@router.post(
    "/submissions/{submission_id}/tasks/{task}/episode",
    response_model=Episode,
    summary="Client mode: the env episode of a task (opened on first call, with the phase's budget)",
    responses=_ERRORS,
)
async def open_task_episode(submission_id: str, task: int, principal: ParticipantDep, ctx: ContextDep) -> Episode:
    submission = await _owned(ctx, principal, submission_id)
    return await client_mode.open_episode(ctx.store, ctx.env, submission, task)


@router.post(
    "/submissions/{submission_id}/tasks/{task}/prediction",
    response_model=PredictionAccepted,
    summary="Client mode: the predicted graph of a task (scored on the server; scores when all are in)",
    responses=_ERRORS,
)
async def post_prediction(
    submission_id: str, task: int, body: PredictionCreate, principal: ParticipantDep, ctx: ContextDep
) -> PredictionAccepted:
    submission = await _owned(ctx, principal, submission_id)
    if 0 <= task < len(submission.tasks):
        truth = await ctx.truths.truth(submission.tasks[task].scene_id)
    else:
        truth = None
    return await client_mode.predict(ctx.store, ctx.env, submission, task, body.edges, truth)  # type: ignore[arg-type]


@router.get(
    "/protocol/openapi.json",
    summary="The policy-server protocol (what a policy server must answer), as OpenAPI",
    response_model=dict[str, Any],
)
async def policy_protocol(ctx: ContextDep) -> dict[str, Any]:
    return ctx.protocol_spec()
