"""The replay record: one interaction in a training scene and the row it revealed (notes §1, §3).

Written to a Redis Stream ``ifr:replay:<name>`` (field ``record``, JSON) by whoever explores (the
env service, atomically with the interaction, when an episode names a stream), read by the model
service's training jobs, kept across loops (the release trained each loop on that loop's data only).

The orchestrator's explore-train runs write their own records (with ``run_id``, ``loop``, the reward and
the belief row it was computed from) through ``append_replay_once``: a record's identity is
``(episode, object)``, an interaction the env grants once, so a rollout that resumes after a crash
between the interaction and the write appends what is missing and never a duplicate.
"""

from __future__ import annotations

import re
import time
from collections import defaultdict
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, Field, model_validator
from redis.asyncio import Redis

STREAM_FIELD = b"record"
_NAME = re.compile(r"^[a-z0-9][a-z0-9._-]{0,63}$")


class ReplayRecord(BaseModel):
    schema_version: Literal[1] = 1
    scene_id: str
    episode_id: str
    step: int = Field(ge=0, description="0-based position of this interaction in its episode")
    object_id: int = Field(ge=0, description="the object acted on (row i)")
    num_objects: int = Field(ge=1)
    changed: list[int] = Field(description="sorted ids j with e_ij = 1: the responders that changed state")
    reward: float | None = None
    policy_version: str | None = None
    model_version: str | None = None
    recorded_at: float = Field(default_factory=time.time)
    run_id: str | None = Field(default=None, description="the explore-train run that made this interaction")
    loop: int | None = Field(default=None, ge=0, description="the run's loop (0-based)")
    belief_before: list[float] | None = Field(
        default=None, description="r_i. [num_objects]: the belief row before the row was revealed (the reward's input)"
    )

    @property
    def record_id(self) -> str:
        """What makes a record unique: the env grants one interaction per (episode, object)."""
        return f"{self.episode_id}:{self.object_id}"

    @model_validator(mode="after")
    def _in_range(self) -> ReplayRecord:
        if self.object_id >= self.num_objects:
            raise ValueError("object_id must be < num_objects")
        if any(j < 0 or j >= self.num_objects for j in self.changed):
            raise ValueError("changed ids must be in [0, num_objects)")
        if self.belief_before is not None and len(self.belief_before) != self.num_objects:
            raise ValueError("belief_before must have num_objects entries")
        self.changed = sorted(set(self.changed))
        return self

    def row(self) -> np.ndarray:
        """The observed row e_i as bool [num_objects]."""
        out = np.zeros(self.num_objects, dtype=bool)
        out[self.changed] = True
        return out


def stream_key(name: str) -> str:
    if not _NAME.match(name):
        raise ValueError(f"replay stream name {name!r} must match {_NAME.pattern}")
    return f"ifr:replay:{name}"


REPLAY_MAX_RECORDS = 500_000
"""Retention of a replay stream: its newest records, about this many (~150 MB at ~300 bytes each);
older ones are trimmed as new ones arrive (Redis' approximate MAXLEN, cheap)."""


async def append_replay(redis: Redis, name: str, record: ReplayRecord, max_records: int = REPLAY_MAX_RECORDS) -> str:
    entry_id: Any = await redis.xadd(
        stream_key(name), {STREAM_FIELD: record.model_dump_json()}, maxlen=max_records, approximate=True
    )
    return entry_id.decode() if isinstance(entry_id, bytes) else str(entry_id)


# KEYS: stream, ids set. ARGV: record id, record JSON, retention. The set and the stream change together
# or not at all; the stream keeps about its newest ARGV[3] records, like append_replay.
_APPEND_ONCE = """
if redis.call('SADD', KEYS[2], ARGV[1]) == 0 then return false end
return redis.call('XADD', KEYS[1], 'MAXLEN', '~', ARGV[3], '*', 'record', ARGV[2])
"""


def ids_key(name: str) -> str:
    """The set of record ids already in stream ``name`` (for ``append_replay_once``)."""
    return stream_key(name) + ":ids"


async def append_replay_once(
    redis: Redis, name: str, record: ReplayRecord, max_records: int = REPLAY_MAX_RECORDS
) -> str | None:
    """Append unless a record with the same ``record_id`` is already in the stream (atomically).
    Returns the new entry id, or None for a record that was already there."""
    reply: Any = await redis.eval(
        _APPEND_ONCE, 2, stream_key(name), ids_key(name), record.record_id, record.model_dump_json(), max_records
    )
    if reply is None:
        return None
    return reply.decode() if isinstance(reply, bytes) else str(reply)


async def read_replay(
    redis: Redis, name: str, *, start: str = "-", end: str = "+", batch: int = 1000
) -> list[ReplayRecord]:
    """Every record of the stream between ``start`` and ``end`` (inclusive), in stream order."""
    key = stream_key(name)
    records: list[ReplayRecord] = []
    cursor = start
    while True:
        entries: Any = await redis.xrange(key, min=cursor, max=end, count=batch)
        for _, fields in entries:
            records.append(ReplayRecord.model_validate_json(fields[STREAM_FIELD]))
        if len(entries) < batch:
            return records
        last = entries[-1][0].decode()
        cursor = "(" + last


def group_trajectories(records: list[ReplayRecord]) -> dict[tuple[str, str], list[ReplayRecord]]:
    """(scene_id, episode_id) -> its records in step order; a repeated step keeps the first."""
    groups: dict[tuple[str, str], dict[int, ReplayRecord]] = defaultdict(dict)
    for record in records:
        groups[(record.scene_id, record.episode_id)].setdefault(record.step, record)
    return {key: [steps[s] for s in sorted(steps)] for key, steps in groups.items()}
