"""Typed clients of the environment service (sync and asyncio), returning the shared wire models.

Scenes come in the binary encoding by default (a 70-object scene is ~1.7 MB of FP32 points; JSON
would be several times larger and far slower to decode).
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterator
from typing import Any

from services.common.http_client import AsyncServiceClient, ServiceClient
from services.common.schemas.episodes import Episode, EpisodeCreate, EpisodeHistory, InteractionResult
from services.common.schemas.scenes import GroundTruth, ScenePage, SceneSummary, SceneView


def _scene_params(
    split: str | None, room_type: str | None, limit: int | None, page_token: str | None
) -> dict[str, Any]:
    params = {"split": split, "room_type": room_type, "limit": limit, "page_token": page_token}
    return {k: v for k, v in params.items() if v is not None}


def _create_body(
    scene_id: str, budget: int | None, budget_fraction: float | None, replay_stream: str | None
) -> dict[str, Any]:
    # not validated here: the server is the one judge of a budget, and answers ApiError 422
    spec = EpisodeCreate.model_construct(
        scene_id=scene_id, budget=budget, budget_fraction=budget_fraction, replay_stream=replay_stream
    )
    return spec.model_dump(mode="json", exclude_none=True)


class EnvClient(ServiceClient):
    def list_scenes(
        self,
        *,
        split: str | None = None,
        room_type: str | None = None,
        limit: int | None = None,
        page_token: str | None = None,
    ) -> ScenePage:
        params = _scene_params(split, room_type, limit, page_token)
        return ScenePage.model_validate(self.request("GET", "/v1/scenes", params=params))

    def iter_scenes(self, *, split: str | None = None, room_type: str | None = None) -> Iterator[SceneSummary]:
        """Every scene matching the filters, following the pages."""
        token: str | None = None
        while True:
            page = self.list_scenes(split=split, room_type=room_type, page_token=token)
            yield from page.items
            if page.next_page_token is None:
                return
            token = page.next_page_token

    def get_scene(self, scene_id: str, *, binary: bool = True) -> SceneView:
        return SceneView.model_validate(self.request("GET", f"/v1/scenes/{scene_id}", binary=binary))

    def ground_truth(self, scene_id: str) -> GroundTruth:
        """Needs an evaluator or admin token."""
        return GroundTruth.model_validate(self.request("GET", f"/v1/scenes/{scene_id}/ground-truth", binary=True))

    def create_episode(
        self,
        scene_id: str,
        *,
        budget: int | None = None,
        budget_fraction: float | None = None,
        replay_stream: str | None = None,
    ) -> Episode:
        body = _create_body(scene_id, budget, budget_fraction, replay_stream)
        return Episode.model_validate(self.request("POST", "/v1/episodes", body=body))

    def interact(self, episode_id: str, object_id: int) -> InteractionResult:
        reply = self.request("POST", f"/v1/episodes/{episode_id}/interactions", body={"object_id": object_id})
        return InteractionResult.model_validate(reply)

    def get_episode(self, episode_id: str) -> EpisodeHistory:
        return EpisodeHistory.model_validate(self.request("GET", f"/v1/episodes/{episode_id}"))

    def close_episode(self, episode_id: str) -> Episode:
        return Episode.model_validate(self.request("DELETE", f"/v1/episodes/{episode_id}"))


class AsyncEnvClient(AsyncServiceClient):
    async def list_scenes(
        self,
        *,
        split: str | None = None,
        room_type: str | None = None,
        limit: int | None = None,
        page_token: str | None = None,
    ) -> ScenePage:
        params = _scene_params(split, room_type, limit, page_token)
        return ScenePage.model_validate(await self.request("GET", "/v1/scenes", params=params))

    async def iter_scenes(
        self, *, split: str | None = None, room_type: str | None = None
    ) -> AsyncIterator[SceneSummary]:
        token: str | None = None
        while True:
            page = await self.list_scenes(split=split, room_type=room_type, page_token=token)
            for item in page.items:
                yield item
            if page.next_page_token is None:
                return
            token = page.next_page_token

    async def get_scene(self, scene_id: str, *, binary: bool = True) -> SceneView:
        return SceneView.model_validate(await self.request("GET", f"/v1/scenes/{scene_id}", binary=binary))

    async def ground_truth(self, scene_id: str) -> GroundTruth:
        reply = await self.request("GET", f"/v1/scenes/{scene_id}/ground-truth", binary=True)
        return GroundTruth.model_validate(reply)

    async def create_episode(
        self,
        scene_id: str,
        *,
        budget: int | None = None,
        budget_fraction: float | None = None,
        replay_stream: str | None = None,
    ) -> Episode:
        body = _create_body(scene_id, budget, budget_fraction, replay_stream)
        return Episode.model_validate(await self.request("POST", "/v1/episodes", body=body))

    async def interact(self, episode_id: str, object_id: int) -> InteractionResult:
        reply = await self.request("POST", f"/v1/episodes/{episode_id}/interactions", body={"object_id": object_id})
        return InteractionResult.model_validate(reply)

    async def get_episode(self, episode_id: str) -> EpisodeHistory:
        return EpisodeHistory.model_validate(await self.request("GET", f"/v1/episodes/{episode_id}"))

    async def close_episode(self, episode_id: str) -> Episode:
        return Episode.model_validate(await self.request("DELETE", f"/v1/episodes/{episode_id}"))
