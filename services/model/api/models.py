"""Model management: list the store's versions, promote one (admin). Promotion hot-swaps this
replica's predictor without a restart; requests in flight finish on the version they started on."""

from __future__ import annotations

from dataclasses import asdict

import anyio
from fastapi import APIRouter, Query

from services.common.auth import AdminDep, EvaluatorDep, ParticipantDep
from services.common.errors import ApiError, ErrorResponse
from services.common.schemas.models import (
    CardUpdate,
    ModelPage,
    ModelVersion,
    PromotionLog,
    PromotionRecord,
    PromotionRequest,
    RandomInitRequest,
    RollbackRequest,
)
from services.model.api.deps import ServingDep
from services.model.store import (
    NothingToRollBack,
    UnknownVersion,
    VersionMeta,
    random_init_version,
    requested_net_config,
)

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
        routes={room: m.version for room, m in serving.routes.items()},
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


@router.get("/promotions", response_model=PromotionLog, responses=_ERRORS, summary="The promotion log, newest first")
async def promotions(_: EvaluatorDep, serving: ServingDep, limit: int = Query(50, ge=1, le=500)) -> PromotionLog:
    log = await anyio.to_thread.run_sync(serving.store.promotions)
    return PromotionLog(items=[PromotionRecord(**asdict(p)) for p in reversed(log[-limit:])])


@router.get("/{version}", response_model=ModelVersion, responses=_ERRORS, summary="One model version")
async def get_version(version: str, _: ParticipantDep, serving: ServingDep) -> ModelVersion:
    meta = await _meta(serving, version)
    return _wire(meta, await anyio.to_thread.run_sync(serving.store.promoted))


@router.patch(
    "/{version}/card",
    response_model=ModelVersion,
    responses={**_ERRORS, 422: {"model": ErrorResponse}},
    summary="Set a version's calibration (applied to every answer of it at once) or validation figures (admin)",
)
async def update_card(version: str, body: CardUpdate, _: AdminDep, serving: ServingDep) -> ModelVersion:
    await _meta(serving, version)
    if body.calibration is not None:
        for name, mapping in (("prior", body.calibration.prior), ("posterior", body.calibration.posterior)):
            where = f"calibration.{name}.params"
            if len(mapping.params) != {"identity": 0, "temperature": 1, "platt": 2, "beta": 3}[mapping.method]:
                raise ApiError.for_field(422, "validation_error", where, f"{mapping.method} takes other params")
            if mapping.method == "temperature" and not mapping.params[0] > 0:
                raise ApiError.for_field(422, "validation_error", where, "a temperature is > 0")
            if mapping.method == "beta" and not min(mapping.params[:2]) >= 0:
                raise ApiError.for_field(422, "validation_error", where, "beta's a and b are >= 0 (a monotone map)")
    fields = body.model_dump(mode="json", exclude_none=True)
    meta = await anyio.to_thread.run_sync(lambda: serving.store.set_card(version, **fields))
    await anyio.to_thread.run_sync(serving.forget, version)
    return _wire(meta, await anyio.to_thread.run_sync(serving.store.promoted))


@router.post(
    "/rollback",
    response_model=ModelVersion,
    responses={**_ERRORS, 409: {"model": ErrorResponse}},
    summary="Serve again the version the current one replaced (admin; for a room type's specialist or the default)",
)
async def rollback(body: RollbackRequest, principal: AdminDep, serving: ServingDep) -> ModelVersion:
    try:
        model = await serving.rollback(room_type=body.room_type, by=principal.subject, why=body.why)
    except NothingToRollBack as exc:
        raise ApiError(409, "nothing_to_roll_back", str(exc)) from None
    return _wire(await _meta(serving, model.version), await anyio.to_thread.run_sync(serving.store.promoted))


@router.post(
    "/{version}/promote",
    response_model=ModelVersion,
    responses=_ERRORS,
    summary="Serve this version from now on (admin), by default or for one room type; no restart, no failed "
    "request; logged with who and why",
)
async def promote(
    version: str, principal: AdminDep, serving: ServingDep, body: PromotionRequest | None = None
) -> ModelVersion:
    body = body or PromotionRequest()
    meta = await _meta(serving, version)
    await serving.promote(version, room_type=body.room_type, by=principal.subject, why=body.why)
    return _wire(meta, await anyio.to_thread.run_sync(serving.store.promoted))
