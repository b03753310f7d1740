"""Scenes of the env service as the networks take them, fetched over HTTP in the binary encoding.

The model service holds no scene data of its own: it asks the env service (as the service subject
``svc:model`` with a short-lived participant token minted from the shared secret) and caches the
encoding, never the clouds.
"""

from __future__ import annotations

import numpy as np

from services.common.auth import issue_token
from services.common.clients.env import AsyncEnvClient
from services.common.errors import ApiError
from services.model.serving import SceneArrays

SERVICE_SUBJECT = "svc:model"


def service_token(secret: str) -> str:
    return issue_token(secret, SERVICE_SUBJECT, ["participant"], ttl_seconds=600)


class EnvScenes:
    def __init__(self, base_url: str, auth_secret: str, timeout: float = 30.0) -> None:
        self.client = AsyncEnvClient(base_url, timeout=timeout)
        self._secret = auth_secret

    async def fetch(self, scene_id: str, field: str = "scene_id") -> SceneArrays:
        """The scene's clouds, centres and scales; 404 naming ``field`` for an unknown scene, 503
        when the env service cannot answer."""
        self.client.token = service_token(self._secret)
        try:
            view = await self.client.get_scene(scene_id)
        except ApiError as exc:
            if exc.status == 404:
                message = f"the env service has no scene {scene_id!r}"
                raise ApiError.for_field(404, "scene_not_found", field, message) from None
            raise ApiError(503, "env_unavailable", f"env service answered {exc.status}: {exc.message}") from None
        except Exception as exc:  # httpx transport errors: the env service is down or unreachable
            raise ApiError(503, "env_unavailable", f"env service unreachable: {exc.__class__.__name__}") from None
        return SceneArrays(
            np.asarray(view.points, dtype=np.float32),
            np.asarray(view.centres, dtype=np.float32),
            np.asarray(view.scales, dtype=np.float32).reshape(-1),
        )

    async def ready_problem(self) -> str | None:
        return await self.client.ready_problem()

    async def aclose(self) -> None:
        await self.client.aclose()
