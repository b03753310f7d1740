"""Typed clients of the model service (sync and asyncio), returning the shared wire models.

Requests that carry or return arrays use the binary encoding by default (``binary=False`` for JSON).
Both clients build the same ``_Call`` descriptions, so they cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np
from pydantic import BaseModel

from services.common.http_client import AsyncServiceClient, ServiceClient
from services.common.schemas.models import (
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
    SessionCreate,
    SessionState,
)

R = TypeVar("R", bound=BaseModel)
Scene = InlineScene | dict[str, np.ndarray]


@dataclass
class _Call(Generic[R]):
    method: str
    path: str
    result: type[R] | None
    body: BaseModel | None = None
    params: dict[str, Any] = field(default_factory=dict)
    arrays: bool = False  # body or answer holds arrays: worth the binary encoding

    def kwargs(self, binary: bool) -> dict[str, Any]:
        use_binary = binary and self.arrays
        body = None
        if self.body is not None:
            body = self.body.model_dump(mode="python" if use_binary else "json", exclude_none=True)
        return dict(body=body, params=self.params or None, binary=use_binary, binary_body=use_binary)

    def parse(self, document: Any) -> Any:
        return None if self.result is None else self.result.model_validate(document)


def _scene(scene: Scene | None) -> InlineScene | None:
    if scene is None or isinstance(scene, InlineScene):
        return scene
    return InlineScene(**scene)


def _observations(observed: list[Observation] | dict[int, list[int]] | None) -> list[Observation]:
    if observed is None:
        return []
    if isinstance(observed, dict):
        return [Observation(object_id=i, changed=list(c)) for i, c in observed.items()]
    return list(observed)


class _Calls:
    """What each endpoint takes and returns; the clients only add the transport."""

    @staticmethod
    def prior(scene_id: str | None, scene: Scene | None, model_version: str | None) -> _Call[PriorResponse]:
        body = PriorRequest(scene_id=scene_id, scene=_scene(scene), model_version=model_version)
        return _Call("POST", "/v1/priors", PriorResponse, body, arrays=True)

    @staticmethod
    def posterior(
        scene_id: str | None, scene: Scene | None, observed: Any, tau: float, model_version: str | None
    ) -> _Call[PosteriorResponse]:
        body = PosteriorRequest(
            scene_id=scene_id,
            scene=_scene(scene),
            observed=_observations(observed),
            tau=tau,
            model_version=model_version,
        )
        return _Call("POST", "/v1/posteriors", PosteriorResponse, body, arrays=True)

    @staticmethod
    def create_session(scene_id: str | None, scene: Scene | None, **options: Any) -> _Call[SessionState]:
        body = SessionCreate(scene_id=scene_id, scene=_scene(scene), **options)
        return _Call("POST", "/v1/sessions", SessionState, body, arrays=True)

    @staticmethod
    def observe(session_id: str, object_id: int, changed: list[int]) -> _Call[SessionState]:
        body = Observation(object_id=object_id, changed=list(changed))
        return _Call("POST", f"/v1/sessions/{session_id}/observations", SessionState, body, arrays=True)


class ModelClient(ServiceClient):
    binary = True

    def _do(self, call: _Call[Any]) -> Any:
        return call.parse(self.request(call.method, call.path, **call.kwargs(self.binary)))

    def prior(
        self, *, scene_id: str | None = None, scene: Scene | None = None, model_version: str | None = None
    ) -> PriorResponse:
        return self._do(_Calls.prior(scene_id, scene, model_version))

    def posterior(
        self,
        *,
        scene_id: str | None = None,
        scene: Scene | None = None,
        observed: Any = None,
        tau: float = 0.9,
        model_version: str | None = None,
    ) -> PosteriorResponse:
        return self._do(_Calls.posterior(scene_id, scene, observed, tau, model_version))

    def create_session(
        self, *, scene_id: str | None = None, scene: Scene | None = None, **options: Any
    ) -> SessionState:
        """options: budget | budget_fraction, stop_threshold, tau, model_version."""
        return self._do(_Calls.create_session(scene_id, scene, **options))

    def observe(self, session_id: str, object_id: int, changed: list[int]) -> SessionState:
        return self._do(_Calls.observe(session_id, object_id, changed))

    def session(self, session_id: str) -> SessionState:
        return self._do(_Call("GET", f"/v1/sessions/{session_id}", SessionState, arrays=True))

    def delete_session(self, session_id: str) -> None:
        self._do(_Call("DELETE", f"/v1/sessions/{session_id}", None))

    def submit_job(self, job: JobRequest) -> JobStatus:
        return self._do(_Call("POST", "/v1/jobs", JobStatus, job))

    def job(self, job_id: str) -> JobStatus:
        return self._do(_Call("GET", f"/v1/jobs/{job_id}", JobStatus))

    def jobs(self, limit: int = 50, page_token: str | None = None) -> JobPage:
        params = {"limit": limit, **({"page_token": page_token} if page_token else {})}
        return self._do(_Call("GET", "/v1/jobs", JobPage, params=params))

    def job_logs(self, job_id: str) -> JobLogs:
        return self._do(_Call("GET", f"/v1/jobs/{job_id}/logs", JobLogs))

    def stop_job(self, job_id: str) -> JobStatus:
        return self._do(_Call("POST", f"/v1/jobs/{job_id}/stop", JobStatus))

    def models(self, limit: int = 50, page_token: str | None = None) -> ModelPage:
        params = {"limit": limit, **({"page_token": page_token} if page_token else {})}
        return self._do(_Call("GET", "/v1/models", ModelPage, params=params))

    def promote(self, version: str) -> ModelVersion:
        return self._do(_Call("POST", f"/v1/models/{version}/promote", ModelVersion))


class AsyncModelClient(AsyncServiceClient):
    """The asyncio twin of ``ModelClient`` (the orchestrator's evaluation loops use it)."""

    binary = True

    async def _do(self, call: _Call[Any]) -> Any:
        return call.parse(await self.request(call.method, call.path, **call.kwargs(self.binary)))

    async def prior(
        self, *, scene_id: str | None = None, scene: Scene | None = None, model_version: str | None = None
    ) -> PriorResponse:
        return await self._do(_Calls.prior(scene_id, scene, model_version))

    async def posterior(
        self,
        *,
        scene_id: str | None = None,
        scene: Scene | None = None,
        observed: Any = None,
        tau: float = 0.9,
        model_version: str | None = None,
    ) -> PosteriorResponse:
        return await self._do(_Calls.posterior(scene_id, scene, observed, tau, model_version))

    async def create_session(
        self, *, scene_id: str | None = None, scene: Scene | None = None, **options: Any
    ) -> SessionState:
        return await self._do(_Calls.create_session(scene_id, scene, **options))

    async def observe(self, session_id: str, object_id: int, changed: list[int]) -> SessionState:
        return await self._do(_Calls.observe(session_id, object_id, changed))

    async def session(self, session_id: str) -> SessionState:
        return await self._do(_Call("GET", f"/v1/sessions/{session_id}", SessionState, arrays=True))

    async def submit_job(self, job: JobRequest) -> JobStatus:
        return await self._do(_Call("POST", "/v1/jobs", JobStatus, job))

    async def job(self, job_id: str) -> JobStatus:
        return await self._do(_Call("GET", f"/v1/jobs/{job_id}", JobStatus))

    async def stop_job(self, job_id: str) -> JobStatus:
        return await self._do(_Call("POST", f"/v1/jobs/{job_id}/stop", JobStatus))

    async def promote(self, version: str) -> ModelVersion:
        return await self._do(_Call("POST", f"/v1/models/{version}/promote", ModelVersion))
