"""Helpers of the model tests that use the real env service: which benchmark scenes, episodes played
on them the way the system plays them, and what the env service counts in its /metrics."""

from __future__ import annotations

from dataclasses import dataclass, field

import httpx
from prometheus_client.parser import text_string_to_metric_families

from services.common.clients.env import EnvClient

ENV_POINTS = 2048  # points per object cloud the env service serves (SceneView.points)
SCENE_ROUTE = "/v1/scenes/{scene_id}"


def small_scenes(explorer: EnvClient, count: int, room_type: str = "bathroom") -> list[str]:
    """The ``count`` train scenes of ``room_type`` with the fewest objects (ties by id): cheap to
    generate on a cold cache, to fetch and to encode. The listing comes from the shipped catalogue."""
    page = explorer.list_scenes(room_type=room_type, split="train", limit=500)
    assert page.next_page_token is None, "listing did not fit one page"
    ranked = sorted(page.items, key=lambda s: (s.num_objects, s.scene_id))
    return [s.scene_id for s in ranked[:count]]


@dataclass
class Replay:
    """What ``play_episodes`` wrote: stream ``ifr:replay:{<stream>}``, one episode per scene."""

    stream: str
    scene_ids: list[str]
    num_objects: dict[str, int] = field(default_factory=dict)
    touched: dict[str, list[int]] = field(default_factory=dict)  # in the order acted on
    positives: dict[str, int] = field(default_factory=dict)  # changed objects revealed per scene

    @property
    def records(self) -> int:
        return sum(len(ids) for ids in self.touched.values())

    @property
    def log_line(self) -> str:
        """What the job worker logs after reading this stream."""
        n = len(self.scene_ids)
        return f"read {self.records} records, {n} episodes over {n} scenes"


def play_episodes(explorer: EnvClient, stream: str, scene_ids: list[str], negatives: int = 8) -> Replay:
    """Per scene: an episode naming ``stream`` (evaluator scope) that acts on every trigger object of
    the ground truth, then on ``negatives`` objects that trigger nothing. The env service appends
    one replay record per interaction; the revealed rows hold the scene's relations as positives."""
    replay = Replay(stream, list(scene_ids))
    for scene_id in scene_ids:
        truth = explorer.ground_truth(scene_id)
        triggers = sorted({r.trigger for r in truth.relations})
        assert triggers, f"{scene_id} has no relations to learn from"
        others = [i for i in range(truth.num_objects) if i not in triggers][:negatives]
        touched = sorted(triggers + others)
        episode = explorer.create_episode(scene_id, budget=len(touched), replay_stream=stream)
        assert episode.replay_stream == stream
        revealed = 0
        for object_id in touched:
            result = explorer.interact(episode.episode_id, object_id)
            expected = sorted(r.responder for r in truth.relations if r.trigger == object_id)
            assert sorted({c.object_id for c in result.changed}) == sorted(set(expected)), result
            revealed += len(result.changed)
        assert result.truncated, "the budget was exactly the objects acted on"
        replay.num_objects[scene_id] = truth.num_objects
        replay.touched[scene_id] = touched
        replay.positives[scene_id] = revealed
    return replay


def scene_fetches(env_url: str) -> float:
    """GET /v1/scenes/{scene_id} requests the env service has answered (any status), from its own
    Prometheus counter: how often a client fetched a scene's clouds."""
    text = httpx.get(f"{env_url}/metrics", timeout=10).text
    return sum(
        sample.value
        for family in text_string_to_metric_families(text)
        if family.name == "ifr_http_requests"
        for sample in family.samples
        if sample.name == "ifr_http_requests_total"
        and sample.labels.get("route") == SCENE_ROUTE
        and sample.labels.get("method") == "GET"
    )
