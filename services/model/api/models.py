"""Model management: list the store's versions, promote one (admin). Promotion hot-swaps this
replica's predictor without a restart; requests in flight finish on the version they started on."""

from __future__ import annotations

from dataclasses import asdict

import anyio
from fastapi import APIRouter, Query

from services.common.auth import AdminDep, EvaluatorDep, ParticipantDep
from services.common.errors import ApiError, ErrorResponse
from services.common.schemas.models import ModelPage, ModelVersion, RandomInitRequest
from services.model.api.deps import ServingDep
from services.model.store import UnknownVersion, VersionMeta, random_init_version, requested_net_config

router = APIRouter(prefix="/v1/models", tags=["models"])
_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (401, 403, 404, 503)}


def _wire(meta: VersionMeta, promoted: str | None) -> ModelVersion:
    return ModelVersion(**asdict(meta), promoted=meta.version == promoted)


@router.get("", response_model=ModelPage, responses=_ERRORS, summary="Model versions, oldest first")
async def list_versions(
    _: ParticipantDep,
    serving: ServingDep,
    limit: int = Query(50, ge=1, le=500),
    page_token: str | None = Query(None, description="next_page_token of the previous page"),
) -> ModelPage:
    metas = await anyio.to_thread.run_sync(serving.store.list)
    promoted = await anyio.to_thread.run_sync(serving.store.promoted)
    start = 0
    if page_token is not None:
        names = [m.version for m in metas]
        if page_token not in names:
            raise ApiError(422, "validation_error", "page_token is not a version of this store")
        start = names.index(page_token) + 1
    page = metas[start : start + limit]
    more = start + limit < len(metas)
    return ModelPage(
        items=[_wire(m, promoted) for m in page],
        next_page_token=page[-1].version if more and page else None,
        promoted=promoted,
        serving=serving.current.version if serving.current else None,
    )


async def _meta(serving: ServingDep, version: str) -> VersionMeta:
    try:
        return await anyio.to_thread.run_sync(serving.store.meta, version)
    except UnknownVersion:
        raise ApiError(404, "unknown_model_version", f"no model version {version!r} in the store") from None


@router.post(
    "/random-init",
    response_model=ModelVersion,
    status_code=201,
    responses={**_ERRORS, 422: {"model": ErrorResponse}},
    summary="A random init of a preset as a store version (evaluator); idempotent: the same config and seed "
    "answer 201 with the same version, made once",
)
async def random_init(body: RandomInitRequest, _: EvaluatorDep, serving: ServingDep) -> ModelVersion:
    try:
        config = requested_net_config(body.net_config)
    except (TypeError, ValueError) as exc:
        raise ApiError(422, "validation_error", f"net_config: {exc}") from None
    meta, _made = await anyio.to_thread.run_sync(random_init_version, serving.store, config, body.seed)
    return _wire(meta, await anyio.to_thread.run_sync(serving.store.promoted))


@router.get("/{version}", response_model=ModelVersion, responses=_ERRORS, summary="One model version")
async def get_version(version: str, _: ParticipantDep, serving: ServingDep) -> ModelVersion:
    meta = await _meta(serving, version)
    return _wire(meta, await anyio.to_thread.run_sync(serving.store.promoted))


@router.post(
    "/{version}/promote",
    response_model=ModelVersion,
    responses=_ERRORS,
    summary="Serve this version from now on (admin); no restart, no failed request",
)
async def promote(version: str, _: AdminDep, serving: ServingDep) -> ModelVersion:
    meta = await _meta(serving, version)
    await serving.promote(version)
    return _wire(meta, version)
