import asyncio

import numpy as np
import pytest
from pydantic import ValidationError

from services.common.redis_client import open_redis
from services.common.replay import ReplayRecord, append_replay, group_trajectories, read_replay


def test_record_row_and_validation() -> None:
    r = ReplayRecord(scene_id="k", episode_id="e", step=0, object_id=1, num_objects=4, changed=[3, 2, 3])
    assert r.changed == [2, 3]
    assert np.array_equal(r.row(), [False, False, True, True])
    with pytest.raises(ValidationError):
        ReplayRecord(scene_id="k", episode_id="e", step=0, object_id=4, num_objects=4, changed=[])


def test_stream_round_trip_through_real_redis(redis_url: str) -> None:
    async def run() -> list[ReplayRecord]:
        redis = open_redis(redis_url)
        for step, obj in enumerate([5, 1, 7]):
            rec = ReplayRecord(scene_id="s1", episode_id="ep", step=step, object_id=obj, num_objects=8, changed=[obj])
            await append_replay(redis, "loop-0", rec)
        await append_replay(
            redis, "loop-0", ReplayRecord(scene_id="s2", episode_id="x", step=0, object_id=0, num_objects=2, changed=[])
        )
        out = await read_replay(redis, "loop-0", batch=2)  # several pages
        await redis.aclose()
        return out

    records = asyncio.run(run())
    assert [r.object_id for r in records] == [5, 1, 7, 0]
    groups = group_trajectories(records)
    assert [r.object_id for r in groups[("s1", "ep")]] == [5, 1, 7]


def test_stream_names_are_checked() -> None:
    from services.common.replay import stream_key

    with pytest.raises(ValueError):
        stream_key("../etc")


def test_a_replay_stream_keeps_about_its_newest_records(redis_url: str) -> None:
    async def scenario() -> int:
        redis = open_redis(redis_url)
        for k in range(1000):
            record = ReplayRecord(scene_id="s", episode_id="e", step=k, object_id=0, num_objects=2, changed=[1])
            await append_replay(redis, "kept", record, max_records=100)
        length = await redis.xlen("ifr:replay:kept")
        await redis.aclose()
        return length

    length = asyncio.run(scenario())
    assert 100 <= length < 300  # approximate trimming: whole stream nodes go, never below the retention


def test_append_once_keeps_one_record_per_episode_and_object(redis_url: str) -> None:
    from services.common.replay import append_replay_once

    async def run() -> tuple[list[str | None], list[ReplayRecord]]:
        redis = open_redis(redis_url)
        rec = ReplayRecord(
            scene_id="s",
            episode_id="ep",
            step=0,
            object_id=2,
            num_objects=3,
            changed=[1],
            reward=1.4,
            run_id="r",
            loop=0,
            belief_before=[0.1, 0.2, 0.3],
        )
        again = rec.model_copy(update={"reward": 9.0})  # a resumed rollout writing the same interaction
        other = rec.model_copy(update={"object_id": 1, "step": 1})
        ids = [await append_replay_once(redis, "once", r) for r in (rec, again, other)]
        out = await read_replay(redis, "once")
        await redis.aclose()
        return ids, out

    ids, records = asyncio.run(run())
    assert ids[0] is not None and ids[1] is None and ids[2] is not None
    assert [(r.object_id, r.reward) for r in records] == [(2, 1.4), (1, 1.4)]
    assert records[0].belief_before == [0.1, 0.2, 0.3] and records[0].run_id == "r"
    with pytest.raises(ValidationError):
        ReplayRecord(scene_id="s", episode_id="e", step=0, object_id=0, num_objects=3, changed=[], belief_before=[0.5])
