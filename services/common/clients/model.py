"""Typed clients of the model service (sync and asyncio), returning the shared wire models.

Requests that carry or return arrays use the binary encoding by default (``binary=False`` for JSON).
Both clients build the same ``Call`` descriptions, so they cannot drift apart.
"""

from __future__ import annotations

from typing import Any

from services.common.clients.episode import Observed
from services.common.http_client import AsyncServiceClient, Call, ServiceClient, segment
from services.common.schemas.models import (
    CardUpdate,
    InlineScene,
    JobLogs,
    JobPage,
    JobRequest,
    JobStatus,
    ModelPage,
    ModelVersion,
    Observation,
    PosteriorRequest,
    PosteriorResponse,
    PriorRequest,
    PriorResponse,
    PromotionLog,
    PromotionRequest,
    RandomInitRequest,
    RollbackRequest,
    SessionCreate,
    SessionState,
)

Scene = InlineScene | dict[str, Any]  # points, centres, scales arrays (and room_type, optionally)


def _scene(scene: Scene | None) -> InlineScene | None:
    if scene is None or isinstance(scene, InlineScene):
        return scene
    return InlineScene.model_validate(scene)


def _observations(observed: list[Observation] | Observed | None) -> list[Observation]:
    if observed is None:
        return []
    if isinstance(observed, dict):
        return [Observation(object_id=int(i), changed=[int(j) for j in c]) for i, c in observed.items()]
    return list(observed)


class Calls:
    """What each endpoint takes and returns; the clients only add the transport."""

    @staticmethod
    def promote(version: str, room_type: str | None, why: str) -> Call[ModelVersion]:
        body = PromotionRequest.model_construct(room_type=room_type, why=why)  # the server validates
        return Call("POST", f"/v1/models/{segment(version)}/promote", ModelVersion, body)

    @staticmethod
    def rollback(room_type: str | None, why: str) -> Call[ModelVersion]:
        return Call(
            "POST", "/v1/models/rollback", ModelVersion, RollbackRequest.model_construct(room_type=room_type, why=why)
        )

    @staticmethod
    def random_init(net_config: dict[str, Any], seed: int) -> Call[ModelVersion]:
        return Call("POST", "/v1/models/random-init", ModelVersion, RandomInitRequest(net_config=net_config, seed=seed))

    @staticmethod
    def prior(
        scene_id: str | None,
        scene: Scene | None,
        model_version: str | None,
        return_features: bool = False,
        raw: bool = False,
    ) -> Call[PriorResponse]:
        body = PriorRequest(
            scene_id=scene_id,
            scene=_scene(scene),
            model_version=model_version,
            return_features=return_features,
            raw=raw,
        )
        return Call("POST", "/v1/priors", PriorResponse, body, arrays=True)

    @staticmethod
    def posterior(
        scene_id: str | None,
        scene: Scene | None,
        observed: Any,
        tau: float,
        model_version: str | None,
        return_features: bool = False,
        raw: bool = False,
    ) -> Call[PosteriorResponse]:
        body = PosteriorRequest(
            raw=raw,
            scene_id=scene_id,
            scene=_scene(scene),
            observed=_observations(observed),
            tau=tau,
            model_version=model_version,
            return_features=return_features,
        )
        return Call("POST", "/v1/posteriors", PosteriorResponse, body, arrays=True)

    @staticmethod
    def create_session(scene_id: str | None, scene: Scene | None, **options: Any) -> Call[SessionState]:
        body = SessionCreate(scene_id=scene_id, scene=_scene(scene), **options)
        return Call("POST", "/v1/sessions", SessionState, body, arrays=True)

    @staticmethod
    def observe(session_id: str, object_id: int, changed: list[int]) -> Call[SessionState]:
        # the request models are strict: numpy integers become Python ints here, at the edge
        body = Observation(object_id=int(object_id), changed=[int(j) for j in changed])
        return Call("POST", f"/v1/sessions/{session_id}/observations", SessionState, body, arrays=True)


class ModelClient(ServiceClient):
    def prior(
        self,
        *,
        scene_id: str | None = None,
        scene: Scene | None = None,
        model_version: str | None = None,
        return_features: bool = False,
        raw: bool = False,
    ) -> PriorResponse:
        return self.call(Calls.prior(scene_id, scene, model_version, return_features, raw))

    def posterior(
        self,
        *,
        scene_id: str | None = None,
        scene: Scene | None = None,
        observed: Any = None,
        tau: float = 0.9,
        model_version: str | None = None,
        return_features: bool = False,
        raw: bool = False,
    ) -> PosteriorResponse:
        return self.call(Calls.posterior(scene_id, scene, observed, tau, model_version, return_features, raw))

    def create_session(
        self, *, scene_id: str | None = None, scene: Scene | None = None, **options: Any
    ) -> SessionState:
        """options: budget | budget_fraction, stop_threshold, tau, model_version."""
        return self.call(Calls.create_session(scene_id, scene, **options))

    def observe(self, session_id: str, object_id: int, changed: list[int]) -> SessionState:
        return self.call(Calls.observe(session_id, object_id, changed))

    def session(self, session_id: str) -> SessionState:
        return self.call(Call("GET", f"/v1/sessions/{session_id}", SessionState, arrays=True))

    def delete_session(self, session_id: str) -> None:
        self.call(Call("DELETE", f"/v1/sessions/{session_id}", None))

    def submit_job(self, job: JobRequest) -> JobStatus:
        return self.call(Call("POST", "/v1/jobs", JobStatus, job))

    def job(self, job_id: str) -> JobStatus:
        return self.call(Call("GET", f"/v1/jobs/{job_id}", JobStatus))

    def jobs(self, limit: int = 50, page_token: str | None = None) -> JobPage:
        params = {"limit": limit, **({"page_token": page_token} if page_token else {})}
        return self.call(Call("GET", "/v1/jobs", JobPage, params=params))

    def job_logs(self, job_id: str) -> JobLogs:
        return self.call(Call("GET", f"/v1/jobs/{job_id}/logs", JobLogs))

    def stop_job(self, job_id: str) -> JobStatus:
        return self.call(Call("POST", f"/v1/jobs/{job_id}/stop", JobStatus))

    def models(self, limit: int = 50, page_token: str | None = None) -> ModelPage:
        params = {"limit": limit, **({"page_token": page_token} if page_token else {})}
        return self.call(Call("GET", "/v1/models", ModelPage, params=params))

    def model(self, version: str) -> ModelVersion:
        return self.call(Call("GET", f"/v1/models/{version}", ModelVersion))

    def promote(self, version: str, *, room_type: str | None = None, why: str = "") -> ModelVersion:
        return self.call(Calls.promote(version, room_type, why))

    def rollback(self, *, room_type: str | None = None, why: str = "") -> ModelVersion:
        return self.call(Calls.rollback(room_type, why))

    def update_card(self, version: str, update: CardUpdate) -> ModelVersion:
        return self.call(Call("PATCH", f"/v1/models/{segment(version)}/card", ModelVersion, update))

    def promotions(self, limit: int = 50) -> PromotionLog:
        return self.call(Call("GET", "/v1/models/promotions", PromotionLog, params={"limit": limit}))

    def random_init(self, net_config: dict[str, Any], seed: int = 0) -> ModelVersion:
        return self.call(Calls.random_init(net_config, seed))


class AsyncModelClient(AsyncServiceClient):
    """The asyncio twin of ``ModelClient`` (the orchestrator's evaluation loops use it)."""

    async def prior(
        self,
        *,
        scene_id: str | None = None,
        scene: Scene | None = None,
        model_version: str | None = None,
        return_features: bool = False,
        raw: bool = False,
    ) -> PriorResponse:
        return await self.call(Calls.prior(scene_id, scene, model_version, return_features, raw))

    async def posterior(
        self,
        *,
        scene_id: str | None = None,
        scene: Scene | None = None,
        observed: Any = None,
        tau: float = 0.9,
        model_version: str | None = None,
        return_features: bool = False,
        raw: bool = False,
    ) -> PosteriorResponse:
        return await self.call(Calls.posterior(scene_id, scene, observed, tau, model_version, return_features, raw))

    async def create_session(
        self, *, scene_id: str | None = None, scene: Scene | None = None, **options: Any
    ) -> SessionState:
        return await self.call(Calls.create_session(scene_id, scene, **options))

    async def observe(self, session_id: str, object_id: int, changed: list[int]) -> SessionState:
        return await self.call(Calls.observe(session_id, object_id, changed))

    async def session(self, session_id: str) -> SessionState:
        return await self.call(Call("GET", f"/v1/sessions/{session_id}", SessionState, arrays=True))

    async def submit_job(self, job: JobRequest) -> JobStatus:
        return await self.call(Call("POST", "/v1/jobs", JobStatus, job))

    async def job(self, job_id: str) -> JobStatus:
        return await self.call(Call("GET", f"/v1/jobs/{job_id}", JobStatus))

    async def stop_job(self, job_id: str) -> JobStatus:
        return await self.call(Call("POST", f"/v1/jobs/{job_id}/stop", JobStatus))

    async def promote(self, version: str, *, room_type: str | None = None, why: str = "") -> ModelVersion:
        return await self.call(Calls.promote(version, room_type, why))

    async def models(self, limit: int = 50) -> ModelPage:
        return await self.call(Call("GET", "/v1/models", ModelPage, params={"limit": limit}))

    async def random_init(self, net_config: dict[str, Any], seed: int = 0) -> ModelVersion:
        return await self.call(Calls.random_init(net_config, seed))
