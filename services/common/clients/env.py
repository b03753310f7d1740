"""Typed clients of the environment service (sync and asyncio), returning the shared wire models.

Scenes come in the binary encoding by default (a 70-object scene is ~1.7 MB of FP32 points; JSON
would be several times larger and far slower to decode). Both clients send the same ``Call``
descriptions of ``_Calls``, so they cannot drift apart.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterator

from services.common.http_client import AsyncServiceClient, Call, ServiceClient, segment
from services.common.replay import ReplayRecord, ReplayTags
from services.common.schemas.benchmark import BenchmarkInfo, EnvReadiness
from services.common.schemas.episodes import (
    Episode,
    EpisodeCreate,
    EpisodeHistory,
    InteractionRequest,
    InteractionResult,
)
from services.common.schemas.replay import ReplayPage
from services.common.schemas.scenes import GroundTruth, ScenePage, SceneSummary, SceneView


class _Calls:
    """What each endpoint takes and returns; the clients only add the transport."""

    @staticmethod
    def list_scenes(
        split: str | None, room_type: str | None, limit: int | None, page_token: str | None
    ) -> Call[ScenePage]:
        params = {"split": split, "room_type": room_type, "limit": limit, "page_token": page_token}
        return Call("GET", "/v1/scenes", ScenePage, params={k: v for k, v in params.items() if v is not None})

    @staticmethod
    def get_scene(scene_id: str) -> Call[SceneView]:
        return Call("GET", f"/v1/scenes/{segment(scene_id)}", SceneView, arrays=True)

    @staticmethod
    def ground_truth(scene_id: str) -> Call[GroundTruth]:
        return Call("GET", f"/v1/scenes/{segment(scene_id)}/ground-truth", GroundTruth, arrays=True)

    @staticmethod
    def create_episode(
        scene_id: str,
        budget: int | None,
        budget_fraction: float | None,
        replay_stream: str | None,
        owner: str | None = None,
        replay_tags: ReplayTags | None = None,
    ) -> Call[Episode]:
        # not validated here: the server is the one judge of a budget, and answers ApiError 422
        body = EpisodeCreate.model_construct(
            scene_id=scene_id,
            budget=budget,
            budget_fraction=budget_fraction,
            replay_stream=replay_stream,
            owner=owner,
            replay_tags=replay_tags,
        )
        return Call("POST", "/v1/episodes", Episode, body)

    @staticmethod
    def interact(episode_id: str, object_id: int) -> Call[InteractionResult]:
        body = InteractionRequest.model_construct(object_id=object_id)
        return Call("POST", f"/v1/episodes/{segment(episode_id)}/interactions", InteractionResult, body)

    @staticmethod
    def get_episode(episode_id: str) -> Call[EpisodeHistory]:
        return Call("GET", f"/v1/episodes/{segment(episode_id)}", EpisodeHistory)

    @staticmethod
    def close_episode(episode_id: str) -> Call[Episode]:
        return Call("DELETE", f"/v1/episodes/{segment(episode_id)}", Episode)

    @staticmethod
    def replay(name: str, limit: int | None, page_token: str | None) -> Call[ReplayPage]:
        params = {"limit": limit, "page_token": page_token}
        return Call(
            "GET", f"/v1/replay/{segment(name)}", ReplayPage, params={k: v for k, v in params.items() if v is not None}
        )

    @staticmethod
    def readiness() -> Call[EnvReadiness]:
        return Call("GET", "/readyz", EnvReadiness)


class EnvClient(ServiceClient):
    def list_scenes(
        self,
        *,
        split: str | None = None,
        room_type: str | None = None,
        limit: int | None = None,
        page_token: str | None = None,
    ) -> ScenePage:
        return self.call(_Calls.list_scenes(split, room_type, limit, page_token))

    def iter_scenes(self, *, split: str | None = None, room_type: str | None = None) -> Iterator[SceneSummary]:
        """Every scene matching the filters, following the pages."""
        token: str | None = None
        while True:
            page = self.list_scenes(split=split, room_type=room_type, page_token=token)
            yield from page.items
            if page.next_page_token is None:
                return
            token = page.next_page_token

    def get_scene(self, scene_id: str) -> SceneView:
        return self.call(_Calls.get_scene(scene_id))

    def ground_truth(self, scene_id: str) -> GroundTruth:
        """Needs an evaluator or admin token."""
        return self.call(_Calls.ground_truth(scene_id))

    def create_episode(
        self,
        scene_id: str,
        *,
        budget: int | None = None,
        budget_fraction: float | None = None,
        replay_stream: str | None = None,
        replay_tags: ReplayTags | None = None,
    ) -> Episode:
        return self.call(_Calls.create_episode(scene_id, budget, budget_fraction, replay_stream, None, replay_tags))

    def interact(self, episode_id: str, object_id: int) -> InteractionResult:
        return self.call(_Calls.interact(episode_id, object_id))

    def get_episode(self, episode_id: str) -> EpisodeHistory:
        return self.call(_Calls.get_episode(episode_id))

    def close_episode(self, episode_id: str) -> Episode:
        return self.call(_Calls.close_episode(episode_id))

    def replay(self, name: str, *, limit: int | None = None, page_token: str | None = None) -> ReplayPage:
        """One page of the replay stream ``name`` (evaluator or admin token); 404 for no such stream."""
        return self.call(_Calls.replay(name, limit, page_token))

    def iter_replay(self, name: str, *, limit: int | None = None) -> Iterator[ReplayRecord]:
        """Every record of the replay stream ``name`` in stream order, following the pages (``limit``
        records each, default the service's)."""
        token: str | None = None
        while True:
            page = self.replay(name, limit=limit, page_token=token)
            yield from page.items
            if page.next_page_token is None:
                return
            token = page.next_page_token

    def benchmark(self) -> BenchmarkInfo:
        """Which benchmark the service serves (its version and seed), from its ready answer; ApiError
        503 while it is not ready."""
        return self.call(_Calls.readiness()).info


class AsyncEnvClient(AsyncServiceClient):
    async def list_scenes(
        self,
        *,
        split: str | None = None,
        room_type: str | None = None,
        limit: int | None = None,
        page_token: str | None = None,
    ) -> ScenePage:
        return await self.call(_Calls.list_scenes(split, room_type, limit, page_token))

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

    async def get_scene(self, scene_id: str) -> SceneView:
        return await self.call(_Calls.get_scene(scene_id))

    async def ground_truth(self, scene_id: str) -> GroundTruth:
        return await self.call(_Calls.ground_truth(scene_id))

    async def create_episode(
        self,
        scene_id: str,
        *,
        budget: int | None = None,
        budget_fraction: float | None = None,
        replay_stream: str | None = None,
        owner: str | None = None,
        replay_tags: ReplayTags | None = None,
    ) -> Episode:
        """``owner`` (evaluator tokens only): open it on behalf of that subject."""
        return await self.call(
            _Calls.create_episode(scene_id, budget, budget_fraction, replay_stream, owner, replay_tags)
        )

    async def interact(self, episode_id: str, object_id: int) -> InteractionResult:
        return await self.call(_Calls.interact(episode_id, object_id))

    async def get_episode(self, episode_id: str) -> EpisodeHistory:
        return await self.call(_Calls.get_episode(episode_id))

    async def close_episode(self, episode_id: str) -> Episode:
        return await self.call(_Calls.close_episode(episode_id))

    async def replay(self, name: str, *, limit: int | None = None, page_token: str | None = None) -> ReplayPage:
        return await self.call(_Calls.replay(name, limit, page_token))

    async def iter_replay(self, name: str, *, limit: int | None = None) -> AsyncIterator[ReplayRecord]:
        token: str | None = None
        while True:
            page = await self.replay(name, limit=limit, page_token=token)
            for item in page.items:
                yield item
            if page.next_page_token is None:
                return
            token = page.next_page_token

    async def benchmark(self) -> BenchmarkInfo:
        return (await self.call(_Calls.readiness())).info
