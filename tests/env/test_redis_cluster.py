"""The same code on Redis Cluster: env's episodes and replay, a model robot session, and the job and
submission records' scripts, against a 3-master cluster started on loopback (tests/redis_cluster.py),
through the real code (in-process apps, as the suites' other tests). A script or transaction over keys
of two slots fails there (CROSSSLOT), so each of these runs is also a check of the key scheme.

The replay protocol (services/env/episodes.py: the spending on the episode's slot, the record on the
stream's) is also played through the failures it is built for, on one server and on the cluster."""

from __future__ import annotations

import asyncio
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from redis.asyncio.cluster import RedisCluster
from redis.crc import key_slot
from redis.exceptions import ConnectionError as RedisConnectionError

from services.common.codec import BINARY_MEDIA_TYPE, pack, unpack
from services.common.redis_client import open_redis
from services.common.replay import ReplayRecord, ReplayTags, cursor_key, read_replay, stream_key
from services.common.schemas.models import JobRequest
from services.common.schemas.replay import ReplayPage
from services.common.schemas.submissions import Submission
from services.env.config import EnvSettings
from services.env.episodes import EpisodeStore, Outcome, episode_key
from services.env.main import create_app as create_env_app
from services.evaluator.queue import EvaluationQueue
from services.evaluator.records import SubmissionStore, TaskResult, board_key, utc_day
from services.model.config import ModelSettings
from services.model.jobs.records import JobRecords, job_key
from services.model.main import create_app as create_model_app
from tests.model._api_data import bearer, make_scene, wait_ready
from tests.redis_cluster import cluster_unsupported

_UNSUPPORTED = cluster_unsupported()
pytestmark = pytest.mark.skipif(_UNSUPPORTED is not None, reason=f"no local Redis Cluster: {_UNSUPPORTED}")

BUDGET = 4
TAGS = ReplayTags(run_id="cluster-run", loop=0, model_version="m1", policy_version="p1")


def _slot(key: str) -> int:
    return key_slot(key.encode())


@pytest.fixture
def cluster_env(redis_cluster_url: str, auth_secret: str, data_dir: Path) -> Iterator[TestClient]:
    settings = EnvSettings(redis_url=redis_cluster_url, auth_secret=auth_secret, data_dir=data_dir)  # type: ignore[arg-type]
    with TestClient(create_env_app(settings)) as client:
        yield client


def test_env_episode_and_replay_on_a_cluster(
    cluster_env: TestClient, auth: dict, scene_id: str, redis_cluster_url: str
) -> None:
    api, headers = cluster_env, auth["evaluator"]
    assert isinstance(api.app.state.redis, RedisCluster)  # type: ignore[attr-defined]
    assert api.get("/readyz").status_code == 200
    stream = f"cluster-{uuid.uuid4().hex[:8]}"
    created = api.post(
        "/v1/episodes",
        json={"scene_id": scene_id, "budget": BUDGET, "replay_stream": stream, "replay_tags": TAGS.model_dump()},
        headers=headers,
    )
    assert created.status_code == 201, created.text
    episode = created.json()
    episode_id, n = episode["episode_id"], episode["num_objects"]
    assert n > BUDGET
    path = f"/v1/episodes/{episode_id}"

    granted = []
    for object_id in range(BUDGET):
        answer = api.post(f"{path}/interactions", json={"object_id": object_id}, headers=headers)
        assert answer.status_code == 200, answer.text
        granted.append(answer.json())
        assert answer.json()["step"] == object_id and answer.json()["budget_left"] == BUDGET - object_id - 1
    again = api.post(f"{path}/interactions", json={"object_id": 1}, headers=headers).json()
    assert again["repeated"] is True and again["step"] == 1  # free: no new record
    refused = api.post(f"{path}/interactions", json={"object_id": BUDGET}, headers=headers)
    assert refused.status_code == 409 and refused.json()["error"]["code"] == "budget_exhausted"
    history = api.get(path, headers=headers).json()
    assert history["budget_left"] == 0 and len(history["interactions"]) == BUDGET
    assert api.delete(path, headers=headers).json()["status"] == "closed"

    # one record per granted interaction, read through the replay page API (two pages) ...
    items: list[ReplayRecord] = []
    token: str | None = None
    while True:
        params: dict[str, Any] = {"limit": 3} | ({"page_token": token} if token else {})
        page = ReplayPage.model_validate(api.get(f"/v1/replay/{stream}", params=params, headers=headers).json())
        items += page.items
        token = page.next_page_token
        if token is None:
            break
    assert [(r.step, r.object_id) for r in items] == [(g["step"], g["object_id"]) for g in granted]
    assert all(r.episode_id == episode_id and r.run_id == "cluster-run" and r.policy_version == "p1" for r in items)
    assert [r.changed for r in items] == [sorted(c["object_id"] for c in g["changed"]) for g in granted]

    # ... and straight from the stream, with the keys in the slots their tags say
    async def from_cluster() -> tuple[list[ReplayRecord], int, int]:
        redis = open_redis(redis_cluster_url)
        try:
            records = await read_replay(redis, stream)
            assert isinstance(redis, RedisCluster)
            cursor = int(await redis.get(cursor_key(stream, episode_id)))
            stream_slot = await redis.cluster_keyslot(stream_key(stream))
            return records, cursor, stream_slot
        finally:
            await redis.aclose()

    records, cursor, stream_slot = asyncio.run(from_cluster())
    assert records == items and cursor == BUDGET
    assert stream_slot == _slot(stream_key(stream)) == _slot(cursor_key(stream, episode_id))
    assert _slot(episode_key(episode_id)) == _slot(episode_key(episode_id) + ":obs")


@pytest.fixture(params=["one-server", "cluster"])
def any_redis_url(request: pytest.FixtureRequest) -> str:
    return str(request.getfixturevalue("redis_url" if request.param == "one-server" else "redis_cluster_url"))


def test_replay_exactly_once_through_concurrency_and_a_crash_between_the_scripts(any_redis_url: str) -> None:
    """Concurrent interactions over the budget write one record per granted step, in step order; a
    process that dies after the spending and before the append leaves the record to the next call on
    the episode: the client's retry (a free repeat), a later interaction, or the close."""

    async def scenario() -> tuple[list[ReplayRecord], list[ReplayRecord], list[str]]:
        redis = open_redis(any_redis_url)
        store = EpisodeStore(redis, idle_ttl_s=60)
        try:
            storm = f"storm-{uuid.uuid4().hex[:8]}"
            facts = await store.create(
                scene_id="s", owner="o", num_objects=30, budget=10, replay_stream=storm, replay_tags=TAGS
            )
            calls = [store.interact(facts, k, "[]", []) for k in range(25)]
            outcomes = await asyncio.gather(*calls, return_exceptions=True)
            granted = sorted(o.step for o in outcomes if isinstance(o, Outcome))
            assert granted == list(range(10)), outcomes
            stormed = await read_replay(redis, storm)

            crashed = f"crash-{uuid.uuid4().hex[:8]}"
            facts = await store.create(scene_id="s", owner="o", num_objects=8, budget=6, replay_stream=crashed)
            real_append = store._append
            dying = {"left": 0}

            async def append(**kw: Any) -> Any:
                if dying["left"]:
                    dying["left"] -= 1
                    raise RedisConnectionError("the process died here")
                return await real_append(**kw)

            store._append = append  # type: ignore[assignment]
            events = []
            for object_id, dies in [(0, True), (0, False), (1, False), (2, True), (3, False), (4, True)]:
                dying["left"] = int(dies)
                try:
                    outcome = await store.interact(
                        facts, object_id, f'[{{"object_id":{object_id},"states":{{}}}}]', [object_id]
                    )
                    events.append(f"{object_id}:{'repeat' if outcome.repeated else 'new'}@{outcome.step}")
                except RedisConnectionError:
                    events.append(f"{object_id}:died")
            assert await store.close(facts.episode_id)  # step 4's record, lost with its answer: the close appends it
            return stormed, await read_replay(redis, crashed), events
        finally:
            await redis.aclose()

    stormed, recovered, events = asyncio.run(scenario())
    assert [r.step for r in stormed] == list(range(10)) and len({r.object_id for r in stormed}) == 10
    assert events == ["0:died", "0:repeat@0", "1:new@1", "2:died", "3:new@3", "4:died"]
    assert [(r.step, r.object_id, r.changed) for r in recovered] == [(k, k, [k]) for k in range(5)]


def test_model_session_round_trip_on_a_cluster(
    redis_cluster_url: str, auth_secret: str, tokens: dict[str, str], tmp_path: Path
) -> None:
    settings = ModelSettings(
        redis_url=redis_cluster_url,  # type: ignore[arg-type]
        auth_secret=auth_secret,  # type: ignore[arg-type]
        store=tmp_path / "models",
        require_env=False,
        env_url="http://127.0.0.1:9",
        init_preset="tiny",
        shipped_dir=None,
        threads=1,
        job_threads=1,
        max_objects=80,
    )
    token = tokens["participant"]
    binary = {**bearer(token), "content-type": BINARY_MEDIA_TYPE, "accept": BINARY_MEDIA_TYPE}
    with TestClient(create_model_app(settings)) as client:
        wait_ready(client)
        assert isinstance(client.app.state.redis, RedisCluster)  # type: ignore[attr-defined]
        started = client.post("/v1/sessions", content=pack({"scene": make_scene(6, seed=3)}), headers=binary)
        assert started.status_code == 201, started.text
        state = unpack(started.content)
        session_id = state["session_id"]
        first = state["next_object"]
        observed = client.post(
            f"/v1/sessions/{session_id}/observations",
            json={"object_id": first, "changed": [(first + 1) % 6]},
            headers={**bearer(token), "accept": BINARY_MEDIA_TYPE},
        )
        assert observed.status_code == 200, observed.text
        after = unpack(observed.content)
        assert after["steps"] == 1 and after["touched"] == [first]
        read = unpack(client.get(f"/v1/sessions/{session_id}", headers=binary).content)
        np.testing.assert_array_equal(read["belief"], after["belief"])  # the stored session, read back
        assert read["belief"][first, (first + 1) % 6] == 1.0
        assert client.delete(f"/v1/sessions/{session_id}", headers=bearer(token)).status_code == 204
        assert client.get(f"/v1/sessions/{session_id}", headers=binary).status_code == 404


def test_job_and_submission_scripts_on_a_cluster(redis_cluster_url: str) -> None:
    """Every multi-key script of the model's job records and the evaluator's records and queue."""

    async def scenario() -> None:
        redis = open_redis(redis_cluster_url)
        try:
            jobs = JobRecords(redis, retention_s=60)
            request = JobRequest(job_id="j1", kind="br", replay_stream="x", net_config={"preset": "tiny"})
            assert await jobs.create("j1", "judge", request, None)
            assert not await jobs.create("j1", "judge", request, None)  # the id is taken
            assert await jobs.with_status("PENDING") == ["j1"]
            assert await jobs.transition("j1", ["PENDING"], "RUNNING", started_at=repr(time.time()))
            await jobs.append_log("j1", "epoch 1")
            assert await jobs.finish("j1", "SUCCEEDED", result_version="v1")
            assert not await jobs.finish("j1", "FAILED")  # ends once
            assert await jobs.with_status("RUNNING") == [] and await jobs.with_status("SUCCEEDED") == ["j1"]
            assert 0 < await redis.ttl(f"{job_key('j1')}:logs") <= 60

            store = SubmissionStore(redis)
            queue = EvaluationQueue(redis, "worker-1", claim_idle_s=30)
            await queue.ensure_group()
            submission = _submission("sub-cluster1")
            made, created = await store.create(submission, daily_quota=2, enqueue=True)
            assert created and not (await store.create(submission, daily_quota=2, enqueue=True))[1]
            delivery = await queue.next(block_s=0.1)
            assert delivery is not None and delivery.submission_id == "sub-cluster1"
            assert await queue.take_slot("alice", "sub-cluster1") and not await queue.take_slot("alice", "sub-other")
            await queue.defer(delivery)  # to the back of the queue: one script on the stream
            again = await queue.next(block_s=0.1)
            assert again is not None and again.submission_id == "sub-cluster1" and again.entry_id != delivery.entry_id
            result = TaskResult(
                task=0,
                scene_id="s",
                room_type="bathroom",
                budget_fraction=0.1,
                num_objects=5,
                interactions=1,
                precision=1,
                recall=1,
                f1=1,
                mcc=1,
            )
            assert await store.commit_task("sub-cluster1", result)
            assert not await store.commit_task("sub-cluster1", result)  # once
            made.status, made.finished_at = "finished", time.time()
            assert await store.save(made) and not await store.save(made)  # finished once
            assert await redis.zscore(board_key("dev"), "sub-cluster1") is not None
            assert [s.submission_id for s in await store.finished("dev")] == ["sub-cluster1"]
            await queue.give_back_slot("alice", "sub-cluster1")
            await queue.ack(again.entry_id)
        finally:
            await redis.aclose()

    asyncio.run(scenario())


def _submission(submission_id: str) -> Submission:
    now = time.time()
    return Submission.model_validate(
        {
            "submission_id": submission_id,
            "owner": "alice",
            "phase": "dev",
            "mode": "policy_server",
            "name": "on a cluster",
            "policy_url": "http://127.0.0.1:9/",
            "status": "submitted",
            "created_at": now,
            "tasks_total": 1,
            "quota_day": utc_day(now),
        }
    )
