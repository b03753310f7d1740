"""Stateless inference: the scene prior (R^b and R^s) and the posterior given observed rows."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter, Request, Response

from services.common.adaptation import final_graph
from services.common.errors import ApiError, ErrorResponse
from services.common.negotiation import BINARY_RESPONSE_DOC, body_doc, parse_body, respond
from services.common.schemas.models import (
    Observation,
    PosteriorRequest,
    PosteriorResponse,
    PriorRequest,
    PriorResponse,
)
from services.model.api.deps import EnvScenesDep, ServingDep, SettingsDep, encoded_scene, served_model
from services.model.api.limits import InferenceDep
from services.model.sessions import observation_problem

router = APIRouter(prefix="/v1", tags=["inference"])
_ERRORS: dict[int | str, dict] = {code: {"model": ErrorResponse} for code in (401, 404, 413, 422, 429, 503)}


@router.post(
    "/priors",
    response_model=PriorResponse,
    summary="Binary prior R^b and scene prior R^s of a scene",
    responses={**BINARY_RESPONSE_DOC, **_ERRORS},
    openapi_extra=body_doc(PriorRequest),
)
async def scene_prior(
    request: Request, _: InferenceDep, serving: ServingDep, env: EnvScenesDep, settings: SettingsDep
) -> Response:
    body = await parse_body(request, PriorRequest)
    model, route = await served_model(body, serving, env)
    scene, reused = await encoded_scene(body, model, serving, env, settings.max_objects)
    prior = await serving.scene_prior(model, scene, body.edge_init, raw=body.raw)
    finite_output(scene.binary_prior, prior)
    return respond(
        request,
        PriorResponse(
            model_version=model.version,
            route=route,
            trained=model.trained,
            num_objects=scene.num_objects,
            binary_prior=scene.binary_prior,
            scene_prior=prior,
            reused_features=reused,
            features=scene.feats if body.return_features else None,
        ),
    )


def finite_output(*arrays: np.ndarray) -> None:
    """422 naming the scene when the network's answer is not finite: the input bounds of
    ``schemas.frame`` should make this unreachable, and an answer that fails the response model
    would otherwise be a 500."""
    if not all(np.isfinite(a).all() for a in arrays):
        raise ApiError.for_field(
            422, "non_finite_output", "scene", "the network's answer for this scene is not finite; check its units"
        )


def observed_rows(observed: list[Observation], n: int) -> dict[int, np.ndarray]:
    """{object: 0/1 row [N]}; 422 naming the entry for unknown objects or an object given twice."""
    rows: dict[int, np.ndarray] = {}
    for k, obs in enumerate(observed):
        problem = observation_problem(obs, n, f"observed.{k}")
        if problem is not None:
            raise problem
        if obs.object_id in rows:
            raise ApiError.for_field(
                422,
                "validation_error",
                f"observed.{k}.object_id",
                f"object {obs.object_id} is observed twice",
                detail="observed twice",
            )
        row = np.zeros(n, dtype=np.float32)
        row[obs.changed] = 1.0
        rows[obs.object_id] = row
    return rows


@router.post(
    "/posteriors",
    response_model=PosteriorResponse,
    summary="Posterior R^(t) given the observed rows",
    responses={**BINARY_RESPONSE_DOC, **_ERRORS},
    openapi_extra=body_doc(PosteriorRequest),
)
async def posterior(
    request: Request, _: InferenceDep, serving: ServingDep, env: EnvScenesDep, settings: SettingsDep
) -> Response:
    body = await parse_body(request, PosteriorRequest)
    model, route = await served_model(body, serving, env)
    scene, _reused = await encoded_scene(body, model, serving, env, settings.max_objects)
    rows = observed_rows(body.observed, scene.num_objects)
    belief = await serving.posterior(model, scene, rows, body.edge_init, raw=body.raw)
    finite_output(belief)
    return respond(
        request,
        PosteriorResponse(
            model_version=model.version,
            route=route,
            trained=model.trained,
            num_objects=scene.num_objects,
            posterior=belief,
            graph=final_graph(belief, body.tau),
            tau=body.tau,
            features=scene.feats if body.return_features else None,
        ),
    )
