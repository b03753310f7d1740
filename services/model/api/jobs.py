"""Training jobs, Ray Jobs style: submit -> 202 + id (the record is in Redis before the answer),
poll, logs, stop from any state; a client-chosen id makes a resubmission idempotent."""

from __future__ import annotations

import uuid

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import JSONResponse

from services.common.auth import EvaluatorDep, Principal, may_access
from services.common.errors import ApiError, ErrorResponse
from services.common.ray_runtime import ADDRESS_ENV, ray_address
from services.common.schemas.models import JobLogs, JobPage, JobRequest, JobStatus
from services.model.api.deps import JobsDep, ServingDep
from services.model.jobs.records import JobRecords
from services.model.store import requested_net_config

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])
_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (401, 403, 404, 409, 422)}


async def _job(records: JobRecords, job_id: str, principal: Principal) -> JobStatus:
    status = await records.get(job_id)
    if status is None or not may_access(principal, status.owner):
        raise ApiError(404, "unknown_job", f"no job {job_id!r}")
    return status


def _same_request(a: JobRequest, b: JobRequest) -> bool:
    return a.model_dump(exclude={"job_id"}) == b.model_dump(exclude={"job_id"})


@router.post(
    "",
    status_code=202,
    response_model=JobStatus,
    responses=_ERRORS,
    summary="Start a training job on a replay stream (evaluator token)",
)
async def submit(
    body: JobRequest, request: Request, principal: EvaluatorDep, records: JobsDep, serving: ServingDep
) -> Response:
    base = body.base_version
    if body.train_workers > 1 and ray_address() is None:
        message = f"train_workers {body.train_workers} needs a Ray cluster: start the model service with {ADDRESS_ENV}"
        raise ApiError.for_field(422, "no_cluster", "train_workers", message)
    if body.net_config is not None:
        try:  # refused here, before anything is queued or allocated, not as a FAILED job later
            requested_net_config(body.net_config)
        except (TypeError, ValueError) as exc:
            raise ApiError(422, "validation_error", f"net_config: {exc}") from None
    elif base is None:
        if serving.current is None:
            raise ApiError(
                409,
                "no_base_version",
                "no version is served: give net_config to start from a random init, or base_version",
            )
        base = serving.current.version
    elif not serving.store.exists(base):
        raise ApiError.for_field(
            404,
            "unknown_model_version",
            "base_version",
            f"no model version {base!r} in the store",
            detail="not in the store",
        )
    job_id = body.job_id or uuid.uuid4().hex
    if not await records.create(job_id, principal.subject, body.model_copy(update={"job_id": job_id}), base):
        existing = await _job(records, job_id, principal)
        if not _same_request(existing.request, body):
            raise ApiError(409, "job_id_taken", f"job {job_id!r} exists with a different request")
        return JSONResponse(existing.model_dump(mode="json"), status_code=202)
    request.app.state.job_runner.wake.set()
    status = await records.get(job_id)
    assert status is not None
    return JSONResponse(status.model_dump(mode="json"), status_code=202)


@router.get("", response_model=JobPage, responses=_ERRORS, summary="Jobs, oldest first")
async def list_jobs(
    principal: EvaluatorDep,
    records: JobsDep,
    limit: int = Query(50, ge=1, le=500),
    page_token: str | None = Query(None, description="next_page_token of the previous page"),
) -> JobPage:
    start = 0
    if page_token is not None:
        if not (page_token.isascii() and page_token.isdigit() and len(page_token) <= 12):  # "²" is a digit to str
            raise ApiError(422, "validation_error", "page_token is not one this service gave")
        start = int(page_token)
    ids = await records.ids(start, limit + 1)
    if start > 0 and not ids:  # a token is given only when more jobs follow: an empty page was never one
        raise ApiError(422, "validation_error", "page_token is not one this service gave")
    items = [s for s in [await records.get(i) for i in ids[:limit]] if s and may_access(principal, s.owner)]
    return JobPage(items=items, next_page_token=str(start + limit) if len(ids) > limit else None)


@router.get("/{job_id}", response_model=JobStatus, responses=_ERRORS, summary="Status and progress")
async def get_job(job_id: str, principal: EvaluatorDep, records: JobsDep) -> JobStatus:
    return await _job(records, job_id, principal)


@router.get("/{job_id}/logs", response_model=JobLogs, responses=_ERRORS, summary="The job's log so far")
async def get_logs(job_id: str, principal: EvaluatorDep, records: JobsDep) -> JobLogs:
    await _job(records, job_id, principal)
    return JobLogs(job_id=job_id, logs=await records.logs(job_id))


@router.post(
    "/{job_id}/stop",
    response_model=JobStatus,
    responses=_ERRORS,
    summary="Stop a job (any state; a finished job stays as it ended)",
)
async def stop_job(job_id: str, request: Request, principal: EvaluatorDep, records: JobsDep) -> JobStatus:
    await _job(records, job_id, principal)
    await request.app.state.job_runner.stop_job(job_id)
    return await _job(records, job_id, principal)
