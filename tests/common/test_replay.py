import asyncio

import numpy as np
import pytest
from pydantic import ValidationError

from services.common.redis_client import open_redis
from services.common.replay import ReplayRecord, group_trajectories, read_replay
from tests.replay_seed import append_replay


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
