"""/v1/episodes in process: creation and budgets, interactions (new, repeated, exhausted, closed),
history, ownership, the idle TTL and the replay stream."""

from __future__ import annotations

import httpx
import pytest
import redis as redis_sync
from fastapi.testclient import TestClient

from services.common.budget import interaction_budget
from services.common.schemas.episodes import Episode, EpisodeHistory, InteractionResult
from services.env.benchmark import dynamics
from services.env.benchmark.store import BenchmarkStore
from services.env.episodes import episode_key
from tests.env._replay import replay_records


def _code(response: httpx.Response) -> str:
    return response.json()["error"]["code"]


def _create(api: TestClient, headers: dict, scene_id: str, **budget: object) -> Episode:
    response = api.post("/v1/episodes", json={"scene_id": scene_id, **budget}, headers=headers)
    assert response.status_code == 201, response.text
    return Episode.model_validate(response.json())


def _act(api: TestClient, headers: dict, episode_id: str, object_id: int) -> httpx.Response:
    return api.post(f"/v1/episodes/{episode_id}/interactions", json={"object_id": object_id}, headers=headers)


def test_create_with_a_count_or_a_fraction(api: TestClient, auth: dict, store: BenchmarkStore, scene_id: str) -> None:
    n = store.load(scene_id).num_objects
    by_count = _create(api, auth["participant"], scene_id, budget=2)
    assert (by_count.budget, by_count.budget_left, by_count.status, by_count.owner) == (2, 2, "open", "alice")
    assert by_count.num_objects == n
    by_fraction = _create(api, auth["participant"], scene_id, budget_fraction=0.3)
    assert by_fraction.budget == interaction_budget(n, fraction=0.3)
    assert _create(api, auth["participant"], scene_id, budget=10_000).budget == n  # capped at N


@pytest.mark.parametrize(
    "body",
    [
        {"budget": 2, "budget_fraction": 0.5},
        {"budget": -1},
        {"budget_fraction": 0.0},
        {"budget_fraction": 1.5},
        {"budget": "two"},
        {"budget": "5"},
        {"budget": True},
        {"budget": 2.0},
        {"budjet": 5},
    ],
)
def test_bad_budget_is_422(api: TestClient, auth: dict, scene_id: str, body: dict) -> None:
    response = api.post("/v1/episodes", json={"scene_id": scene_id, **body}, headers=auth["participant"])
    assert response.status_code == 422
    assert _code(response) == "validation_error"


def test_no_budget_named_is_the_default_of_ten_percent(api: TestClient, auth: dict, scene_id: str) -> None:
    episode = _create(api, auth["participant"], scene_id)
    assert episode.budget == interaction_budget(episode.num_objects, fraction=0.1)


@pytest.mark.parametrize("scene_id", ["../episodes", "kitchen-train-0000?x=1", "Kitchen/0", "a\u00e9"])
def test_scene_ids_outside_the_pattern_are_422(api: TestClient, auth: dict, scene_id: str) -> None:
    response = api.post("/v1/episodes", json={"scene_id": scene_id, "budget": 1}, headers=auth["participant"])
    assert response.status_code == 422
    assert [d["field"] for d in response.json()["error"]["details"]] == ["scene_id"]


def test_nan_budget_fraction_is_422(api: TestClient, auth: dict, scene_id: str) -> None:
    body = '{"scene_id": "' + scene_id + '", "budget_fraction": NaN}'  # json.dumps would refuse NaN
    response = api.post(
        "/v1/episodes", content=body, headers={**auth["participant"], "content-type": "application/json"}
    )
    assert response.status_code == 422


def test_create_needs_a_token_and_a_known_scene(api: TestClient, auth: dict) -> None:
    assert api.post("/v1/episodes", json={"scene_id": "x", "budget": 1}).status_code == 401
    response = api.post(
        "/v1/episodes", json={"scene_id": "kitchen-train-9999", "budget": 1}, headers=auth["participant"]
    )
    assert response.status_code == 404
    assert _code(response) == "scene_not_found"


def test_interactions_reveal_rows_spend_budget_and_truncate(
    api: TestClient, auth: dict, store: BenchmarkStore, scene_id: str
) -> None:
    scene = store.load(scene_id)
    episode = _create(api, auth["participant"], scene_id, budget=2)
    first = InteractionResult.model_validate(_act(api, auth["participant"], episode.episode_id, 0).json())
    expected = dynamics.observe(scene, 0)
    assert {c.object_id: c.states for c in first.changed} == expected
    assert [c.object_id for c in first.changed] == sorted(expected)
    assert (first.step, first.repeated, first.budget_left, first.truncated) == (0, False, 1, False)
    assert first.lastActionSuccess and first.errorMessage == ""

    again = InteractionResult.model_validate(_act(api, auth["participant"], episode.episode_id, 0).json())
    assert again.repeated and again.changed == first.changed and again.step == 0 and again.budget_left == 1

    last = InteractionResult.model_validate(_act(api, auth["participant"], episode.episode_id, 1).json())
    assert (last.step, last.budget_left, last.truncated) == (1, 0, True)

    spent = _act(api, auth["participant"], episode.episode_id, 2)
    assert spent.status_code == 409
    assert _code(spent) == "budget_exhausted"
    # a repeat costs nothing, so it is still answered after the budget is spent
    assert _act(api, auth["participant"], episode.episode_id, 1).json()["repeated"] is True


def test_unknown_object_and_unknown_episode(api: TestClient, auth: dict, store: BenchmarkStore, scene_id: str) -> None:
    n = store.load(scene_id).num_objects
    episode = _create(api, auth["participant"], scene_id, budget=1)
    for object_id in (n, -1):
        response = _act(api, auth["participant"], episode.episode_id, object_id)
        assert response.status_code == 422, object_id
    assert _code(_act(api, auth["participant"], episode.episode_id, n)) == "unknown_object"
    missing = _act(api, auth["participant"], "00000000-0000-4000-8000-000000000000", 0)
    assert missing.status_code == 404
    assert _code(missing) == "episode_not_found"
    assert api.get("/v1/episodes/nope", headers=auth["participant"]).status_code == 404
    # an id naming another key of the episode must not reach Redis as a key name
    assert api.get(f"/v1/episodes/{episode.episode_id}:obs", headers=auth["participant"]).status_code == 404
    assert _act(api, auth["participant"], f"{episode.episode_id}:obs", 0).status_code == 404
    assert api.delete("/v1/episodes/nope", headers=auth["participant"]).status_code == 404
    assert _act(api, {}, episode.episode_id, 0).status_code == 401


def test_history_lists_first_interactions_in_order(api: TestClient, auth: dict, scene_id: str) -> None:
    episode = _create(api, auth["participant"], scene_id, budget=3)
    for object_id in (2, 0, 2):
        assert _act(api, auth["participant"], episode.episode_id, object_id).status_code == 200
    history = EpisodeHistory.model_validate(
        api.get(f"/v1/episodes/{episode.episode_id}", headers=auth["participant"]).json()
    )
    assert [(i.object_id, i.step, i.budget_left) for i in history.interactions] == [(2, 0, 2), (0, 1, 1)]
    assert history.budget_left == 1 and history.status == "open"


def test_delete_closes_the_episode(api: TestClient, auth: dict, scene_id: str) -> None:
    episode = _create(api, auth["participant"], scene_id, budget=3)
    closed = api.delete(f"/v1/episodes/{episode.episode_id}", headers=auth["participant"])
    assert closed.status_code == 200 and closed.json()["status"] == "closed"
    refused = _act(api, auth["participant"], episode.episode_id, 0)
    assert refused.status_code == 409
    assert _code(refused) == "episode_closed"
    assert api.delete(f"/v1/episodes/{episode.episode_id}", headers=auth["participant"]).status_code == 200
    assert api.get(f"/v1/episodes/{episode.episode_id}", headers=auth["participant"]).json()["status"] == "closed"


def test_another_participant_cannot_see_or_step_it(api: TestClient, auth: dict, scene_id: str) -> None:
    episode = _create(api, auth["participant"], scene_id, budget=3)
    path = f"/v1/episodes/{episode.episode_id}"
    for response in (
        api.get(path, headers=auth["participant2"]),
        _act(api, auth["participant2"], episode.episode_id, 0),
        api.delete(path, headers=auth["participant2"]),
    ):
        assert response.status_code == 404
        assert _code(response) == "episode_not_found"
    assert api.get(path, headers=auth["participant"]).json()["budget_left"] == 3  # bob spent nothing
    assert api.get(path, headers=auth["evaluator"]).status_code == 200  # evaluators see every episode


def test_idle_ttl_is_refreshed_on_use_and_expiry_is_404(
    api: TestClient, auth: dict, scene_id: str, redis_url: str
) -> None:
    episode = _create(api, auth["participant"], scene_id, budget=3)
    key = episode_key(episode.episode_id)
    client = redis_sync.Redis.from_url(redis_url)
    try:
        assert 0 < client.ttl(key) <= episode.idle_ttl_s
        client.expire(key, 5)
        _act(api, auth["participant"], episode.episode_id, 0)
        assert client.ttl(key) > 5 and client.ttl(key + ":obs") > 5
        client.delete(key, key + ":obs")  # what expiry does
    finally:
        client.close()
    gone = _act(api, auth["participant"], episode.episode_id, 1)
    assert gone.status_code == 404
    assert api.get(f"/v1/episodes/{episode.episode_id}", headers=auth["participant"]).status_code == 404


def test_replay_stream_needs_an_evaluator_and_records_new_interactions(
    api: TestClient, auth: dict, store: BenchmarkStore, scene_id: str, redis_url: str
) -> None:
    body = {"scene_id": scene_id, "budget": 2, "replay_stream": "loop-0"}
    refused = api.post("/v1/episodes", json=body, headers=auth["participant"])
    assert refused.status_code == 403
    assert (
        api.post("/v1/episodes", json={**body, "replay_stream": "Bad Name"}, headers=auth["evaluator"]).status_code
        == 422
    )
    episode = _create(api, auth["evaluator"], scene_id, budget=2, replay_stream="loop-0")
    for object_id in (1, 1, 0):
        _act(api, auth["evaluator"], episode.episode_id, object_id)
    records = replay_records(redis_url, "loop-0")
    scene = store.load(scene_id)
    assert [(r.step, r.object_id) for r in records] == [(0, 1), (1, 0)]
    assert records[0].episode_id == episode.episode_id and records[0].num_objects == scene.num_objects
    assert records[0].changed == sorted(dynamics.observe(scene, 1))
    assert records[0].run_id is None  # no tags named


def test_replay_tags_name_who_made_every_record(api: TestClient, auth: dict, scene_id: str, redis_url: str) -> None:
    tags = {"run_id": "run-a", "loop": 2, "model_version": "v7", "policy_version": "p2"}
    untagged = {"scene_id": scene_id, "budget": 2, "replay_tags": tags}
    refused = api.post("/v1/episodes", json=untagged, headers=auth["evaluator"])
    assert refused.status_code == 422  # tags without a stream would go nowhere
    episode = _create(api, auth["evaluator"], scene_id, budget=2, replay_stream="tagged", replay_tags=tags)
    for object_id in (3, 0):
        _act(api, auth["evaluator"], episode.episode_id, object_id)
    records = replay_records(redis_url, "tagged")
    assert [(r.object_id, r.run_id, r.loop, r.model_version, r.policy_version) for r in records] == [
        (3, "run-a", 2, "v7", "p2"),
        (0, "run-a", 2, "v7", "p2"),
    ]


def test_a_rule_over_two_fields_names_both(api: TestClient, auth: dict, scene_id: str) -> None:
    body = {"scene_id": scene_id, "budget": 2, "budget_fraction": 0.5}
    response = api.post("/v1/episodes", json=body, headers=auth["participant"])
    assert response.status_code == 422
    assert [d["field"] for d in response.json()["error"]["details"]] == ["budget", "budget_fraction"]
