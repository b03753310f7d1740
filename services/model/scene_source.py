"""Scenes of the env service as the networks take them, fetched over HTTP in the binary encoding.

The model service holds no scene data of its own: it asks the env service (as the service subject
``svc:model`` with a short-lived participant token minted from the shared secret) and caches the
encoding, never the clouds. A scene read is idempotent, so a flaky env is retried with backoff
(tenacity); an env that stays down is a 503 of this service, never a 500.
"""

from __future__ import annotations

from collections import OrderedDict

import httpx
import numpy as np
from tenacity import AsyncRetrying, retry_if_exception, stop_after_attempt, wait_exponential_jitter

from services.common.auth import issue_token
from services.common.clients.env import AsyncEnvClient
from services.common.errors import RETRY_AFTER_S, ApiError
from services.common.schemas.scenes import SceneView
from services.model.serving import SceneArrays

SERVICE_SUBJECT = "svc:model"
ENV_ATTEMPTS = 3


def _transient(exc: BaseException) -> bool:
    return isinstance(exc, httpx.TransportError) or (isinstance(exc, ApiError) and exc.status in {502, 503, 504})


class EnvUnavailable(ApiError):
    """The env service is down: a dependency failure, 503 with Retry-After (never the client's fault)."""

    def __init__(self, message: str) -> None:
        super().__init__(503, "env_unavailable", message)

    @property
    def headers(self) -> dict[str, str]:
        return {"Retry-After": str(RETRY_AFTER_S)}


def service_token(secret: str) -> str:
    return issue_token(secret, SERVICE_SUBJECT, ["participant"], ttl_seconds=600)


class EnvScenes:
    def __init__(self, base_url: str, auth_secret: str, timeout: float = 30.0) -> None:
        self.client = AsyncEnvClient(base_url, timeout=timeout)
        self._secret = auth_secret
        self._room_types: dict[str, str] = {}  # a scene's room type never changes
        self._fetched: OrderedDict[str, SceneArrays] = OrderedDict()  # read for routing, not yet encoded

    async def room_type(self, scene_id: str, field: str = "scene_id") -> str:
        """The scene's room type (routes it to its specialist): fetched once per scene, and the clouds
        fetched with it are kept for the encode that follows."""
        if scene_id not in self._room_types:
            self._fetched[scene_id] = await self.fetch(scene_id, field)
            while len(self._fetched) > 8:
                self._fetched.popitem(last=False)
        return self._room_types[scene_id]

    async def fetch(self, scene_id: str, field: str = "scene_id") -> SceneArrays:
        """The scene's clouds, centres and scales; 404 naming ``field`` for an unknown scene, 503
        (with Retry-After) when the env service cannot answer after ``ENV_ATTEMPTS`` tries."""
        if scene_id in self._fetched:
            return self._fetched.pop(scene_id)
        self.client.token = service_token(self._secret)
        try:
            view = await self._get_scene(scene_id)
        except ApiError as exc:
            if exc.status == 404:
                message = f"the env service has no scene {scene_id!r}"
                raise ApiError.for_field(404, "scene_not_found", field, message) from None
            if exc.status == 429:
                raise exc from None  # the env's build limit: the client may retry, as it says
            raise EnvUnavailable(f"env service answered {exc.status}: {exc.message}") from None
        except httpx.HTTPError as exc:  # transport errors: the env service is down or unreachable
            raise EnvUnavailable(f"env service unreachable: {exc.__class__.__name__}") from None
        self._room_types[scene_id] = view.room_type
        return SceneArrays(
            np.asarray(view.points, dtype=np.float32),
            np.asarray(view.centres, dtype=np.float32),
            np.asarray(view.scales, dtype=np.float32).reshape(-1),
        )

    async def _get_scene(self, scene_id: str) -> SceneView:
        # reading a scene is idempotent: transport errors and 502/503/504 are retried with backoff
        async for attempt in AsyncRetrying(
            stop=stop_after_attempt(ENV_ATTEMPTS),
            wait=wait_exponential_jitter(multiplier=0.1, max=1.0),
            retry=retry_if_exception(_transient),
            reraise=True,
        ):
            with attempt:
                return await self.client.get_scene(scene_id)
        raise AssertionError("unreachable: tenacity reraises the last error")

    async def ready_problem(self) -> str | None:
        return await self.client.ready_problem()

    async def aclose(self) -> None:
        await self.client.aclose()
