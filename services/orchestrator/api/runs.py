"""``/v1/runs``: explore-train runs as jobs (Ray Jobs' shape): submit -> 202 + id, status, logs, stop.
The route only records the run in Redis and wakes the worker; the worker drives it (worker.py). Every
status answered carries its ``queue_position`` while it waits for a worker (computed on each read,
runs.py); ``GET /v1/runs?active=true`` lists the queue itself."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request, Response

from services.common.auth import EvaluatorDep, Principal, may_access
from services.common.errors import ApiError, ErrorResponse
from services.common.ray_runtime import ADDRESS_ENV, ray_address
from services.common.schemas.runs import ACTIVE_RUN_STATES, TERMINAL_RUN_STATES, RunLogs, RunPage, RunRequest, RunStatus
from services.orchestrator.runs import RunStore

router = APIRouter(prefix="/v1/runs", tags=["runs"])
_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (401, 403, 404, 422)}


def get_store(request: Request) -> RunStore:
    return request.app.state.runs


StoreDep = Annotated[RunStore, Depends(get_store)]


async def _owned(store: RunStore, principal: Principal, run_id: str) -> RunStatus:
    status = await store.get(run_id)
    if status is None or not may_access(principal, status.owner):
        raise ApiError(404, "run_not_found", f"no run {run_id!r}")
    status.stop_requested = await store.stop_requested(run_id)
    await _place(store, [status])
    return status


async def _place(store: RunStore, runs: list[RunStatus]) -> None:
    """Set each active run's queue position (None for the ones a worker drives)."""
    if any(r.status in ACTIVE_RUN_STATES for r in runs):
        positions = await store.queue_positions()
        for run in runs:
            run.queue_position = positions.get(run.run_id)


@router.post("", status_code=202, response_model=RunStatus, summary="Start an explore-train run", responses=_ERRORS)
async def start_run(
    body: RunRequest, principal: EvaluatorDep, store: StoreDep, request: Request, response: Response
) -> RunStatus:
    if body.promote == "force" and not principal.has("admin"):
        raise ApiError.for_field(
            403, "insufficient_scope", "promote", "promote 'force' (served whatever it scores) needs an admin token"
        )
    if body.rollout_workers > 1 and ray_address() is None:
        message = (
            f"rollout_workers {body.rollout_workers} needs a Ray cluster: start the orchestrator with {ADDRESS_ENV}"
        )
        raise ApiError.for_field(422, "no_cluster", "rollout_workers", message)
    status, created = await store.create(body, principal.subject)
    await _place(store, [status])
    if created:
        await store.log(status.run_id, f"submitted by {principal.subject}: {body.model_dump_json()}")
        request.app.state.run_worker.wake.set()
    else:
        response.status_code = 200
    return status


@router.get(
    "", response_model=RunPage, summary="Runs, newest first; or the active ones, in queue order", responses=_ERRORS
)
async def list_runs(
    principal: EvaluatorDep,
    store: StoreDep,
    limit: int = 50,
    active: Annotated[
        bool, Query(description="only the runs queued or running, in the order the workers take them up")
    ] = False,
) -> RunPage:
    limit = max(1, min(limit, 500))
    runs = (await store.queue())[:limit] if active else await store.recent(limit)
    items = [r for r in runs if may_access(principal, r.owner)]
    await _place(store, items)
    return RunPage(items=items)


@router.get(
    "/{run_id}", response_model=RunStatus, summary="A run's state, loop, interactions, figures, ETA", responses=_ERRORS
)
async def get_run(run_id: str, principal: EvaluatorDep, store: StoreDep) -> RunStatus:
    return await _owned(store, principal, run_id)


@router.get("/{run_id}/logs", response_model=RunLogs, summary="A run's log lines", responses=_ERRORS)
async def run_logs(run_id: str, principal: EvaluatorDep, store: StoreDep) -> RunLogs:
    await _owned(store, principal, run_id)
    return RunLogs(run_id=run_id, logs=await store.logs(run_id))


@router.post(
    "/{run_id}/stop", response_model=RunStatus, summary="Stop a run (idempotent, any state)", responses=_ERRORS
)
async def stop_run(run_id: str, principal: EvaluatorDep, store: StoreDep) -> RunStatus:
    status = await _owned(store, principal, run_id)
    if status.status in TERMINAL_RUN_STATES:
        return status
    await store.request_stop(run_id)
    if status.status == "PENDING":
        status.status, status.message = "STOPPED", "stopped before it started"
        status.queue_position = None
        await store.save(status)
    status.stop_requested = True
    return status
