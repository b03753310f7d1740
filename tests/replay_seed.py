"""Seeds a replay stream directly, for tests of its readers (the model's training jobs): in the system
the one writer is env's interaction script, which appends each record atomically with the budget."""

from __future__ import annotations

from typing import Any

from redis.asyncio import Redis

from services.common.replay import REPLAY_MAX_RECORDS, STREAM_FIELD, ReplayRecord, stream_key


async def append_replay(redis: Redis, name: str, record: ReplayRecord) -> str:
    entry_id: Any = await redis.xadd(
        stream_key(name), {STREAM_FIELD: record.model_dump_json()}, maxlen=REPLAY_MAX_RECORDS, approximate=True
    )
    return entry_id.decode() if isinstance(entry_id, bytes) else str(entry_id)
