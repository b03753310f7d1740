"""Robot sessions: played to the end, budgets, ownership, and surviving a restart of the service."""

from __future__ import annotations

import asyncio
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient

from services.common.adaptation import decide
from services.common.clients.model import AsyncModelClient, ModelClient
from services.common.codec import BINARY_MEDIA_TYPE, pack, unpack
from services.model.bundle import ModelBundle
from services.model.store import ModelStore, VersionMeta
from services.nets.config import NetConfig
from tests.model._api_data import bearer, learnable_scene, make_scene

BINARY = {"content-type": BINARY_MEDIA_TYPE, "accept": BINARY_MEDIA_TYPE}


def start(client: TestClient, token: str, scene: dict[str, np.ndarray], **options: object) -> dict:
    answer = client.post("/v1/sessions", content=pack({"scene": scene, **options}), headers={**bearer(token), **BINARY})
    assert answer.status_code == 201, answer.text
    return unpack(answer.content)


def observe(client: TestClient, token: str, session_id: str, object_id: int, changed: list[int]):
    return client.post(
        f"/v1/sessions/{session_id}/observations",
        json={"object_id": object_id, "changed": changed},
        headers={**bearer(token), "accept": BINARY_MEDIA_TYPE},
    )


def test_session_played_to_the_end(client, tokens) -> None:
    token = tokens["participant"]
    scene, truth = learnable_scene(8, 128, seed=2)
    state = start(client, token, scene, budget_fraction=1.0)
    assert state["steps"] == 0 and state["owner"] == "alice" and state["belief"].shape == (8, 8)
    # the first pick is the paper's rule on the prior
    assert state["next_object"] == decide(state["belief"], []).next_object
    steps = 0
    while not state["stop"]:
        i = state["next_object"]
        changed = [int(j) for j in np.flatnonzero(truth[i])]
        answer = observe(client, token, state["session_id"], i, changed)
        assert answer.status_code == 200, answer.text
        state = unpack(answer.content)
        steps += 1
        np.testing.assert_array_equal(state["belief"][i], truth[i].astype(np.float32))
        assert steps <= 8
    assert state["steps"] == steps == len(state["touched"]) and state["next_object"] is None
    assert state["reason"] in {"confident", "all_touched"}
    for i in state["touched"]:
        np.testing.assert_array_equal(state["graph"][i], truth[i])
    current = unpack(client.get(f"/v1/sessions/{state['session_id']}", headers={**bearer(token), **BINARY}).content)
    np.testing.assert_array_equal(current["graph"], state["graph"])
    assert current["steps"] == steps and current["stop"] is True


def test_budget_stops_the_session_and_refuses_more(client, tokens) -> None:
    token = tokens["participant"]
    state = start(client, token, make_scene(8, seed=4), budget_fraction=0.25)
    assert state["budget"] == 2 and state["budget_left"] == 2
    for _ in range(2):
        state = unpack(observe(client, token, state["session_id"], state["next_object"], []).content)
    assert state["stop"] is True and state["reason"] == "budget_spent" and state["budget_left"] == 0
    untouched = next(i for i in range(8) if i not in state["touched"])
    refused = observe(client, token, state["session_id"], untouched, [])
    assert refused.status_code == 409 and refused.json()["error"]["code"] == "budget_exhausted"


def test_repeat_observation_is_a_conflict(client, tokens) -> None:
    token = tokens["participant"]
    state = start(client, token, make_scene(4))
    assert observe(client, token, state["session_id"], 1, [2]).status_code == 200
    again = observe(client, token, state["session_id"], 1, [])
    assert again.status_code == 409 and again.json()["error"]["code"] == "already_observed"


def test_concurrent_observations_of_one_session_all_land(client, tokens) -> None:
    """Eight posts at once to one session (two robots' arms, say): each lands once, none drops
    another's row (an update that finds the session changed under it starts again from there). An
    evaluator's token: a participant's may have only two requests in flight."""
    token = tokens["evaluator"]
    state = start(client, token, make_scene(10, seed=7), budget_fraction=1.0)
    rows = {i: [(i + 1) % 10] for i in range(8)}
    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(lambda i: observe(client, token, state["session_id"], i, rows[i]), rows))
    assert [a.status_code for a in answers] == [200] * 8, [a.text for a in answers if a.status_code != 200]
    assert sorted(unpack(a.content)["steps"] for a in answers) == list(range(1, 9))  # one after another
    final = unpack(client.get(f"/v1/sessions/{state['session_id']}", headers={**bearer(token), **BINARY}).content)
    assert sorted(final["touched"]) == list(rows) and final["steps"] == 8
    for i, changed in rows.items():
        expected = np.zeros(10, dtype=np.float32)
        expected[changed] = 1.0
        np.testing.assert_array_equal(final["belief"][i], expected)


def test_sessions_belong_to_their_owner(client, tokens) -> None:
    state = start(client, tokens["participant"], make_scene(3))
    path = f"/v1/sessions/{state['session_id']}"
    assert client.get(path, headers=bearer(tokens["participant2"])).status_code == 404
    assert client.get(path, headers=bearer(tokens["evaluator"])).status_code == 200
    assert client.delete(path, headers=bearer(tokens["participant2"])).status_code == 404
    assert client.delete(path, headers=bearer(tokens["participant"])).status_code == 204
    assert client.get(path, headers=bearer(tokens["participant"])).status_code == 404


def test_a_session_stored_before_the_layout_split_is_served_and_rewritten(client, tokens, model_settings) -> None:
    """Sessions outlive a restart, so an upgrade meets sessions in the layout before the scene and the
    belief were split (one ``arrays`` field of all five arrays): they answer as before, and their next
    observation writes the new layout."""
    import redis as redis_sync

    from services.model.sessions import session_key

    token = tokens["participant"]
    state = start(client, token, make_scene(6, seed=5), budget_fraction=1.0)
    key = session_key(state["session_id"])
    with redis_sync.Redis.from_url(model_settings.redis_url.get_secret_value()) as redis:
        fields = redis.hgetall(key)
        assert set(fields) == {b"meta", b"scene", b"belief"}
        old = {**unpack(fields[b"scene"]), **unpack(fields[b"belief"])}
        redis.hset(key, "arrays", pack(old))
        redis.hdel(key, "scene", "belief")
        read = unpack(client.get(f"/v1/sessions/{state['session_id']}", headers={**bearer(token), **BINARY}).content)
        np.testing.assert_array_equal(read["belief"], state["belief"])
        answer = observe(client, token, state["session_id"], read["next_object"], [0])
        assert answer.status_code == 200, answer.text
        assert set(redis.hgetall(key)) == {b"meta", b"scene", b"belief"}
        np.testing.assert_array_equal(unpack(redis.hget(key, "scene"))["feats"], old["feats"])
    again = unpack(client.get(f"/v1/sessions/{state['session_id']}", headers={**bearer(token), **BINARY}).content)
    assert again["steps"] == 1 and again["touched"] == [read["next_object"]]


def test_sessions_expire_after_their_idle_ttl(model_settings, tokens) -> None:
    from services.model.main import create_app
    from tests.model._api_data import wait_ready

    with TestClient(create_app(model_settings.model_copy(update={"session_ttl_s": 1}))) as client:
        wait_ready(client)
        state = start(client, tokens["participant"], make_scene(3))
        time.sleep(1.3)
        gone = client.get(f"/v1/sessions/{state['session_id']}", headers=bearer(tokens["participant"]))
        assert gone.status_code == 404 and gone.json()["error"]["code"] == "unknown_session"


def add_version(store_dir: Path, name: str, seed: int) -> None:
    store = ModelStore(store_dir)
    store.add(
        ModelBundle.random_init(NetConfig.tiny(), seed=seed),
        VersionMeta(version=name, trained=True, created_at=time.time(), config=NetConfig.tiny().to_dict()),
    )


def test_sessions_survive_a_restart_and_keep_their_version(start_service, service_env, env, tokens) -> None:
    # deployed as it runs: after the real env service (IFR_ENV_URL), counted in /readyz
    model = start_service("model", extra_env={"IFR_MODEL_INIT_PRESET": "tiny"})
    robot = ModelClient(model.url, tokens["participant"])
    scene = make_scene(6, seed=8)
    state = robot.create_session(scene=scene, budget=4)
    first_version = state.model_version
    state = robot.observe(state.session_id, state.next_object or 0, [1])

    add_version(Path(service_env["IFR_MODEL_STORE"]), "v-next", seed=1)
    ModelClient(model.url, tokens["admin"]).promote("v-next")
    assert robot.prior(scene=scene).model_version == "v-next"
    model.restart()

    resumed = robot.session(state.session_id)
    assert resumed.model_version == first_version and resumed.steps == 1
    np.testing.assert_array_equal(resumed.belief, state.belief)
    after = robot.observe(state.session_id, resumed.next_object or 0, [])
    assert after.model_version == first_version and after.steps == 2 and after.budget_left == 2
    assert robot.prior(scene=scene).model_version == "v-next"

    async def resume_async() -> None:  # the asyncio client speaks the same models
        client = AsyncModelClient(model.url, tokens["participant"])
        again = await client.session(state.session_id)
        assert again.steps == 2 and again.model_version == first_version
        posterior = await client.posterior(scene=scene, observed={0: [1]})
        assert posterior.model_version == "v-next" and posterior.posterior.shape == (6, 6)
        await client.aclose()

    asyncio.run(resume_async())
