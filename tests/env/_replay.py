"""Reading a replay stream from a test (synchronous code around the async Redis helpers)."""

from __future__ import annotations

import asyncio

from services.common.redis_client import open_redis
from services.common.replay import ReplayRecord, read_replay


def replay_records(redis_url: str, name: str) -> list[ReplayRecord]:
    async def read() -> list[ReplayRecord]:
        redis = open_redis(redis_url)
        try:
            return await read_replay(redis, name)
        finally:
            await redis.aclose()

    return asyncio.run(read())
