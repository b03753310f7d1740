"""The replay record: one interaction in a training scene and the row it revealed (see
docs/reference.md, "Replay and loops").

Written to a Redis Stream ``ifr:replay:{<name>}`` (field ``record``, JSON) by the env service alone,
exactly once per interaction that spends the budget, when an episode names a stream (the stream's
per-episode cursors ``ifr:replay:{<name>}:cursor:<episode id>`` see to that: services/env/episodes.py);
read by the model service's training jobs and, by clients, through env's ``GET /v1/replay/{name}`` (pages of
``schemas.replay.ReplayPage``); kept across loops (the release trained each loop on that loop's data
only). An episode opened by an explore-train run also names its ``ReplayTags`` (run, loop, model and
policy versions), which env copies into every record. What PPO needs beyond the record (the belief
the decision was made on, the reward) is the run's trajectory, kept in the run's own store.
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
STREAM_NAME_PATTERN = r"^[a-z0-9][a-z0-9._-]{0,63}$"
"""What a replay stream's name may look like (the episode that names it, the route that reads it)."""
_NAME = re.compile(STREAM_NAME_PATTERN)


class ReplayTags(BaseModel):
    """Who made an episode's interactions: set when the episode is opened, copied into each record."""

    run_id: str | None = Field(default=None, max_length=128, description="the explore-train run")
    loop: int | None = Field(default=None, ge=0, description="the run's loop (0-based)")
    model_version: str | None = Field(default=None, max_length=128, description="the model that chose")
    policy_version: str | None = Field(default=None, max_length=128, description="the policy that chose")


class ReplayRecord(ReplayTags):
    schema_version: Literal[1] = 1
    scene_id: str
    episode_id: str
    step: int = Field(ge=0, description="0-based position of this interaction in its episode")
    object_id: int = Field(ge=0, description="the object acted on (row i)")
    num_objects: int = Field(ge=1)
    changed: list[int] = Field(description="sorted ids j with e_ij = 1: the responders that changed state")
    recorded_at: float = Field(default_factory=time.time)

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
        self.changed = sorted(set(self.changed))
        return self

    def row(self) -> np.ndarray:
        """The observed row e_i as bool [num_objects]."""
        out = np.zeros(self.num_objects, dtype=bool)
        out[self.changed] = True
        return out


def stream_key(name: str) -> str:
    """The stream's key; its name is the hash tag, shared by its cursors (services/common/redis_client.py)."""
    if not _NAME.match(name):
        raise ValueError(f"replay stream name {name!r} must match {_NAME.pattern}")
    return f"ifr:replay:{{{name}}}"


def cursor_key(name: str, episode_id: str) -> str:
    """How many of the episode's records the stream holds (env's append step), in the stream's slot."""
    return f"{stream_key(name)}:cursor:{episode_id}"


def untagged_stream_name(key: str) -> str | None:
    """``ifr:replay:<name>`` as streams were named before hash tags: its key now, else None."""
    name = key.removeprefix("ifr:replay:")
    return stream_key(name) if name != key and _NAME.match(name) else None


REPLAY_MAX_RECORDS = 500_000
"""Retention of a replay stream: its newest records, about this many (~150 MB at ~300 bytes each);
older ones are trimmed as new ones arrive (Redis' approximate MAXLEN, cheap)."""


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
