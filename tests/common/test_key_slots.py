"""Every Lua script and transaction of env, the model service and the evaluator touches keys of one
Redis Cluster slot (services/common/redis_client.py, key naming), checked with Redis Cluster's own
slot function on the keys the code builds; and no new script or transaction appears without being
added here. tests/env/test_redis_cluster.py runs them on a real cluster."""

from __future__ import annotations

import asyncio
import re
import uuid
from pathlib import Path

from redis.crc import key_slot

from services.common.redis_client import open_redis, rename_untagged_keys
from services.common.replay import cursor_key, stream_key, untagged_stream_name
from services.env.episodes import EpisodeFacts, episode_key, obs_key
from services.evaluator import queue, records
from services.model.jobs.records import ACTIVE, INDEX, job_key, untagged_job_key
from services.model.sessions import session_key

ROOT = Path(__file__).resolve().parents[2]

# file -> how many script calls and transactions it makes, each covered by a test below
SITES = {
    "services/env/episodes.py": 5,  # _INTERACT, _CLOSE, _APPEND; state's and create's transactions
    "services/env/replay.py": 1,  # a replay page's snapshot (one stream key)
    "services/model/sessions.py": 2,  # the creation's transaction, _SAVE_IF (both the session's one hash)
    "services/model/jobs/records.py": 2,  # _CREATE, _TRANSITION
    "services/evaluator/records.py": 3,  # _CREATE, _SAVE, _SWAP (a record and its quota set)
    "services/evaluator/queue.py": 3,  # _TAKE, _GIVE_BACK (one key each), _DEFER (the stream)
}
_SITE = re.compile(r"register_script\(|\.eval\(_|transaction=True|\.lock\(")


def slots(*keys: str) -> set[int]:
    return {key_slot(key.encode()) for key in keys}


def test_every_script_and_transaction_is_listed() -> None:
    found = {}
    for path in sorted((ROOT / "services").rglob("*.py")):
        relative = path.relative_to(ROOT).as_posix()
        if relative.startswith("services/orchestrator/"):
            continue  # its runs store is not cluster-ready yet (docs/architecture.md, Redis keys)
        count = len(_SITE.findall(path.read_text()))
        if count:
            found[relative] = count
    assert found == SITES, "a script or transaction changed: check that its keys share one slot, then list it"


def test_an_episode_and_its_replay_cursor() -> None:
    episode_id = str(uuid.uuid4())
    facts = EpisodeFacts(episode_id, "s", "o", 5, 3, "run.r1", 0.0)
    assert len(slots(facts.key, obs_key(episode_id), episode_key(episode_id))) == 1  # _INTERACT, _CLOSE, state
    assert len(slots(stream_key("run.r1"), cursor_key("run.r1", episode_id))) == 1  # _APPEND
    # an episode's keys follow its id, not its stream: episodes spread over the cluster
    assert len(slots(*(episode_key(str(uuid.uuid4())) for _ in range(200)))) > 150


def test_sessions_spread_over_the_cluster() -> None:
    # a session is one hash (its updates are a compare-and-set on it, no lock key): slots follow the id
    assert len(slots(*(session_key(str(uuid.uuid4())) for _ in range(200)))) > 150


def test_the_job_family_is_one_slot() -> None:
    assert len(slots(job_key("a"), job_key("a") + ":logs", job_key("b"), INDEX, ACTIVE)) == 1


def test_the_evaluator_family_is_one_slot() -> None:
    keys = [
        records._key("sub-1"),
        records.tasks_key("sub-1"),
        records._key("sub-1", "episodes"),
        records.ALL,
        f"{records._PREFIX}owner:alice",
        records.quota_key("dev", "alice", "20250101"),
        records.board_key("dev"),
        records.cancel_key("sub-1"),
        queue.STREAM,
        queue._SLOT + "alice",
    ]
    assert len(slots(*keys)) == 1
    assert all(key.startswith(queue.KEYS) for key in keys)


def test_keys_named_before_the_tags_map_to_their_names_now() -> None:
    assert untagged_stream_name("ifr:replay:run.r1") == stream_key("run.r1")
    assert untagged_stream_name(stream_key("run.r1")) is None
    assert untagged_stream_name(cursor_key("run.r1", "e")) is None
    assert untagged_job_key("ifr:model:job:j1") == job_key("j1")
    assert untagged_job_key("ifr:model:job:j1:logs") == job_key("j1") + ":logs"
    assert untagged_job_key("ifr:model:jobs") == INDEX and untagged_job_key("ifr:model:jobs:active") == ACTIVE
    assert untagged_job_key(job_key("j1")) is None
    assert queue.untagged_key("ifr:sub:sub-1:tasks") == records.tasks_key("sub-1")
    assert queue.untagged_key("ifr:sub:queue") == queue.STREAM
    assert queue.untagged_key(records.ALL) is None


def test_a_servers_untagged_keys_are_renamed_once(redis_url: str) -> None:
    """A stack's replay streams (with their consumer group), job records and submissions written under
    the names before the tags read on under the new ones; a key already renamed is left alone."""

    async def scenario() -> tuple[int, int, list[bytes], dict, bytes | None, int]:
        redis = open_redis(redis_url)
        try:
            await redis.xadd("ifr:replay:run.old", {"record": "{}"})
            await redis.xgroup_create("ifr:replay:run.old", "ifr:model:train", id="0")
            await redis.hset("ifr:model:job:j1", mapping={"status": "SUCCEEDED"})
            await redis.zadd("ifr:model:jobs", {"j1": 1.0})
            await redis.set("ifr:sub:sub-1", "{}")
            await redis.set(records._key("sub-2"), "kept")
            await redis.set("ifr:sub:sub-2", "older copy")
            renames = [
                ("ifr:replay:*", untagged_stream_name),
                ("ifr:model:job*", untagged_job_key),
                ("ifr:sub:*", queue.untagged_key),
            ]
            first = await rename_untagged_keys(redis, "ifr:test:keys-tagged", renames)
            await redis.set("ifr:sub:sub-3", "{}")  # written by old code after the marker: not looked for again
            second = await rename_untagged_keys(redis, "ifr:test:keys-tagged", renames)
            groups = await redis.xinfo_groups(stream_key("run.old"))
            return (
                first,
                second,
                await redis.zrange(INDEX, 0, -1),
                await redis.hgetall(job_key("j1")),
                await redis.get(records._key("sub-2")),
                len(groups),
            )
        finally:
            await redis.aclose()

    first, second, index, job, kept, groups = asyncio.run(scenario())
    assert first == 4 and second == 0  # stream, job hash, job index, sub-1; sub-2's new name already taken
    assert index == [b"j1"] and job == {b"status": b"SUCCEEDED"} and kept == b"kept" and groups == 1
