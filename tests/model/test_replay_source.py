"""The training jobs' consumer group on a real Redis: a job trains on all replay so far and
acknowledges exactly the entries it used; one appended meanwhile is left for the next job."""

from __future__ import annotations

import asyncio

from services.common.redis_client import open_redis
from services.common.replay import ReplayRecord, stream_key
from services.model.jobs.replay_source import GROUP, acknowledge, claim, group_state
from tests.replay_seed import append_replay


def record(step: int, episode: str = "e1") -> ReplayRecord:
    return ReplayRecord(scene_id="s", episode_id=episode, step=step, object_id=step % 3, num_objects=3, changed=[0])


def test_a_job_acknowledges_only_what_it_used(redis_url: str) -> None:
    async def scenario() -> None:
        redis = open_redis(redis_url)
        try:
            assert (await claim(redis, "loop", "job-0")).records == []  # missing stream: nothing created
            assert not await redis.exists(stream_key("loop"))
            ids = [await append_replay(redis, "loop", record(k)) for k in range(5)]
            first = await claim(redis, "loop", "job-1")
            assert first.upto == ids[-1] and first.delivered == 5 and len(first.records) == 5
            late = await append_replay(redis, "loop", record(5))  # appended while job-1 trains
            assert await acknowledge(redis, first) == 5
            state = await group_state(redis, "loop")
            assert state is not None and (state.lag, state.pending, state.last_delivered) == (1, 0, ids[-1])
            # the next job trains on ALL replay so far but takes delivery of the new entry only
            second = await claim(redis, "loop", "job-2")
            assert second.upto == late and second.delivered == 1 and len(second.records) == 6
            # it fails: nothing acknowledged, the entry stays pending ...
            await append_replay(redis, "loop", record(6))
            third = await claim(redis, "loop", "job-3")
            assert third.delivered == 1 and len(third.records) == 7
            pending = await redis.xpending(stream_key("loop"), GROUP)
            assert pending["pending"] == 2
            # ... until a job that used it succeeds: it acknowledges its own and the failed job's
            assert await acknowledge(redis, third) == 2
            assert await group_state(redis, "loop") == type(state)(third.upto or "", 0, 0)
            assert await acknowledge(redis, third) == 0  # idempotent
        finally:
            await redis.aclose()

    asyncio.run(scenario())
