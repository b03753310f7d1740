"""Replay for a training job through the Redis consumer group ``ifr:model:train`` of ``ifr:replay:{<name>}``.

A job trains on ALL replay so far (every loop's, acknowledged or not) and acknowledges exactly what
it used: at start it fixes ``upto``, the newest entry id, and takes delivery of the entries after
the group's cursor up to ``upto`` (counted first, so an entry appended meanwhile is never
delivered); once its version is saved it acknowledges every pending entry up to ``upto`` (its own
and those a failed earlier job took but never acknowledged, which this job trained on too). A
record appended during the job stays new for the next one; a job that fails acknowledges nothing.
The group's lag and pending count therefore say how much replay no saved version has seen yet.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from redis.exceptions import ResponseError

from services.common.redis_client import RedisClient
from services.common.replay import STREAM_FIELD, ReplayRecord, stream_key

GROUP = "ifr:model:train"
_BATCH = 1000


@dataclass(frozen=True)
class ReplaySnapshot:
    """All records of a stream up to ``upto`` (stream order), and how many of them were new to the group."""

    stream: str
    upto: str | None  # newest entry id used; None for an empty or missing stream
    records: list[ReplayRecord]
    delivered: int  # entries this job took delivery of (new to the group)


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _after(entry_id: str) -> str:
    return "(" + entry_id


async def ensure_group(redis: RedisClient, key: str) -> None:
    """Create the group at the start of the stream (the stream must exist); idempotent."""
    try:
        await redis.xgroup_create(key, GROUP, id="0")
    except ResponseError as exc:
        if "BUSYGROUP" not in str(exc):
            raise


async def _last_delivered(redis: RedisClient, key: str) -> str:
    for group in await redis.xinfo_groups(key):
        if _text(group["name"]) == GROUP:
            return _text(group["last-delivered-id"])
    raise RuntimeError(f"consumer group {GROUP} of {key} vanished")


async def _count(redis: RedisClient, key: str, start: str, end: str) -> int:
    n, cursor = 0, start
    while True:
        entries: Any = await redis.xrange(key, min=cursor, max=end, count=_BATCH)
        n += len(entries)
        if len(entries) < _BATCH:
            return n
        cursor = _after(_text(entries[-1][0]))


async def _read_all(redis: RedisClient, key: str, end: str) -> list[ReplayRecord]:
    records: list[ReplayRecord] = []
    cursor = "-"
    while True:
        entries: Any = await redis.xrange(key, min=cursor, max=end, count=_BATCH)
        records += [ReplayRecord.model_validate_json(fields[STREAM_FIELD]) for _, fields in entries]
        if len(entries) < _BATCH:
            return records
        cursor = _after(_text(entries[-1][0]))


async def claim(redis: RedisClient, name: str, consumer: str) -> ReplaySnapshot:
    """Fix ``upto``, take delivery (as ``consumer``) of the group's new entries up to it, return all
    records up to it. An empty or missing stream gives an empty snapshot and creates nothing."""
    key = stream_key(name)
    newest: Any = await redis.xrevrange(key, count=1)
    if not newest:
        return ReplaySnapshot(name, None, [], 0)
    upto = _text(newest[0][0])
    await ensure_group(redis, key)
    cursor = await _last_delivered(redis, key)
    todo = await _count(redis, key, _after(cursor), upto) if cursor != upto else 0
    delivered = 0
    while delivered < todo:
        got: Any = await redis.xreadgroup(GROUP, consumer, {key: ">"}, count=min(_BATCH, todo - delivered))
        if not got:
            break
        delivered += len(got[0][1])
    return ReplaySnapshot(name, upto, await _read_all(redis, key, upto), delivered)


async def acknowledge(redis: RedisClient, snapshot: ReplaySnapshot) -> int:
    """Acknowledge every pending entry of the group up to ``snapshot.upto``; -> how many."""
    if snapshot.upto is None:
        return 0
    key = stream_key(snapshot.stream)
    acked = 0
    while True:
        pending: Any = await redis.xpending_range(key, GROUP, min="-", max=snapshot.upto, count=_BATCH)
        if not pending:
            return acked
        acked += int(await redis.xack(key, GROUP, *[_text(p["message_id"]) for p in pending]))


@dataclass(frozen=True)
class GroupState:
    """The group's view of a stream: entries never delivered (lag) and delivered but unacknowledged."""

    last_delivered: str
    lag: int
    pending: int


async def group_state(redis: RedisClient, name: str) -> GroupState | None:
    """None while no job has read the stream."""
    key = stream_key(name)
    try:
        groups = await redis.xinfo_groups(key)
    except ResponseError:
        return None
    for group in groups:
        if _text(group["name"]) == GROUP:
            last = _text(group["last-delivered-id"])
            lag = await _count(redis, key, _after(last), "+")
            return GroupState(last, lag, int(group["pending"]))
    return None
