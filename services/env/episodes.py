"""Episode state, kept in Redis only, so any replica serves any episode and a restart loses none.

Keys (all expire together after the idle TTL, refreshed on every use), the episode id their hash tag:
- ``ifr:env:episode:{<id>}``: hash of the episode's facts plus ``status`` and ``spent``;
- ``ifr:env:episode:{<id>}:obs``: hash ``object id -> "<step>:<changed JSON>"``, the first observation
  of each object acted on.

The budget check, the spending and the history append are ONE Lua script on the episode's slot:
concurrent requests can never spend more than the budget. When the episode names a replay stream,
its record goes to the stream in a second script, on the stream's slot (a run's episodes share one
stream, so the two cannot share a tag; that is what lets the same code run on Redis Cluster). What
the single script used to guarantee, the pair still does:

- **Exactly once, in step order.** The stream keeps, per episode, a cursor
  ``ifr:replay:{<name>}:cursor:<id>``: how many of the episode's records it holds. The append script
  adds the record of step ``k`` only when the cursor is ``k`` and moves it on in the same step, so a
  retried or concurrent append never writes a record twice.
- **No answer without its record.** A granted interaction (new or a free repeat), a refused one over
  the budget and a close are answered only after the cursor has passed every step granted so far: an
  append that finds the cursor behind its step (a process died between the two scripts, or a
  concurrent request's append has not run yet) first appends the missing steps, rebuilt from the
  episode's ``obs`` hash, which the first script wrote atomically with the spending. So a record can
  be missing only for an interaction nobody was ever answered for, and only until the next call on
  that episode (a client retrying it gets a free repeat, which appends it).
- The cursor lives as long as the episode: every call that refreshes the episode's TTL refreshes the
  cursor's after it, so a cursor never expires under a live episode (which would append again).

A process-local cache holds only facts that never change after creation (scene, owner, budget), so it
cannot go stale across replicas.
"""

from __future__ import annotations

import json
import re
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from redis.typing import EncodableT, FieldT

from services.common.errors import ApiError
from services.common.redis_client import RedisClient
from services.common.replay import REPLAY_MAX_RECORDS, ReplayRecord, ReplayTags, cursor_key, stream_key

# ids are str(uuid4()); anything else is unknown, and must never reach a key name (``<id>:obs``!)
_ID = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")


def episode_key(episode_id: str) -> str:
    return f"ifr:env:episode:{{{episode_id}}}"


def obs_key(episode_id: str) -> str:
    return episode_key(episode_id) + ":obs"


# KEYS: meta, obs (the episode's slot). ARGV: object id, changed JSON, ttl.
_INTERACT = """
local meta = redis.call('HMGET', KEYS[1], 'status', 'budget', 'spent')
if not meta[1] then return {'missing'} end
if meta[1] ~= 'open' then return {'closed'} end
redis.call('EXPIRE', KEYS[1], ARGV[3])
redis.call('EXPIRE', KEYS[2], ARGV[3])
local budget = tonumber(meta[2])
local spent = tonumber(meta[3])
local prev = redis.call('HGET', KEYS[2], ARGV[1])
if prev then return {'repeat', budget - spent, prev} end
if spent >= budget then return {'exhausted', 0} end
redis.call('HSET', KEYS[2], ARGV[1], spent .. ':' .. ARGV[2])
redis.call('EXPIRE', KEYS[2], ARGV[3])
redis.call('HSET', KEYS[1], 'spent', spent + 1)
return {'new', budget - spent - 1, spent .. ':' .. ARGV[2]}
"""

# KEYS: meta, obs. ARGV: ttl. Closing never recreates an expired episode; returns -1 for a gone one,
# else what was spent (the steps whose records the stream must hold before the close is answered).
_CLOSE = """
if redis.call('EXISTS', KEYS[1]) == 0 then return -1 end
redis.call('HSET', KEYS[1], 'status', 'closed')
redis.call('EXPIRE', KEYS[1], ARGV[1])
redis.call('EXPIRE', KEYS[2], ARGV[1])
return tonumber(redis.call('HGET', KEYS[1], 'spent'))
"""

# KEYS: replay stream, the episode's cursor in it (the stream's slot). ARGV: ttl, the stream's
# retention in records (approximate MAXLEN), the step of the first record given, then the records of
# consecutive steps. Appends the record of step n only while the cursor is n (exactly once, in step
# order); a first step past the cursor is a gap: nothing is written, the caller sends the missing ones.
_APPEND = """
local n = tonumber(redis.call('GET', KEYS[2]) or '0')
local first = tonumber(ARGV[3])
if first > n then return {'gap', n} end
for i = 4, #ARGV do
  if first + i - 4 == n then
    redis.call('XADD', KEYS[1], 'MAXLEN', '~', ARGV[2], '*', 'record', ARGV[i])
    n = n + 1
  end
end
redis.call('SET', KEYS[2], n, 'EX', ARGV[1])
return {'ok', n}
"""
_APPEND_TRIES = 3  # a gap filled once stays filled; more only if a cursor vanished meanwhile


@dataclass(frozen=True)
class EpisodeFacts:
    """What never changes after an episode is created."""

    episode_id: str
    scene_id: str
    owner: str
    num_objects: int
    budget: int
    replay_stream: str | None
    created_at: float
    replay_tags: ReplayTags | None = None

    @property
    def key(self) -> str:
        return episode_key(self.episode_id)

    def record(self, step: int, object_id: int, changed: list[int]) -> str:
        """The replay record of ``step`` as stream JSON."""
        tags = self.replay_tags.model_dump() if self.replay_tags else {}
        record = ReplayRecord(
            **tags,
            scene_id=self.scene_id,
            episode_id=self.episode_id,
            step=step,
            object_id=object_id,
            num_objects=self.num_objects,
            changed=changed,
        )
        return record.model_dump_json()


@dataclass(frozen=True)
class Outcome:
    """A granted interaction: ``step`` of the first interaction on the object and its ``changed`` JSON."""

    repeated: bool
    step: int
    changed_json: str
    budget_left: int


@dataclass(frozen=True)
class EpisodeState:
    facts: EpisodeFacts
    status: str
    spent: int
    observations: dict[int, tuple[int, str]]  # object id -> (step, changed JSON)


def not_found(episode_id: str) -> ApiError:
    return ApiError(404, "episode_not_found", f"no episode {episode_id!r} (unknown, expired or not yours)")


def _split_obs(value: bytes | str) -> tuple[int, str]:
    text = value.decode() if isinstance(value, bytes) else value
    step, _, changed = text.partition(":")
    return int(step), changed


class EpisodeStore:
    def __init__(
        self,
        redis: RedisClient,
        idle_ttl_s: int,
        facts_cache_size: int = 10_000,
        replay_max_records: int = REPLAY_MAX_RECORDS,
    ) -> None:
        self.redis = redis
        self.idle_ttl_s = idle_ttl_s
        self.replay_max_records = replay_max_records
        self._interact = redis.register_script(_INTERACT)
        self._close = redis.register_script(_CLOSE)
        self._append = redis.register_script(_APPEND)
        self._facts: OrderedDict[str, EpisodeFacts] = OrderedDict()
        self._facts_cache_size = facts_cache_size

    async def create(
        self,
        *,
        scene_id: str,
        owner: str,
        num_objects: int,
        budget: int,
        replay_stream: str | None,
        replay_tags: ReplayTags | None = None,
    ) -> EpisodeFacts:
        facts = EpisodeFacts(
            str(uuid.uuid4()), scene_id, owner, num_objects, budget, replay_stream, time.time(), replay_tags
        )
        mapping: dict[FieldT, EncodableT] = {
            "scene_id": scene_id,
            "owner": owner,
            "num_objects": num_objects,
            "budget": budget,
            "replay_stream": replay_stream or "",
            "replay_tags": replay_tags.model_dump_json() if replay_tags else "",
            "created_at": repr(facts.created_at),
            "status": "open",
            "spent": 0,
        }
        async with self.redis.pipeline(transaction=True) as pipe:
            pipe.hset(facts.key, mapping=mapping)
            pipe.expire(facts.key, self.idle_ttl_s)
            await pipe.execute()
        self._remember(facts)
        return facts

    def cached_facts(self, episode_id: str) -> EpisodeFacts | None:
        """The episode's fixed facts if this process has them, without asking Redis."""
        return self._facts.get(episode_id)

    async def facts(self, episode_id: str) -> EpisodeFacts | None:
        """The episode's fixed facts: from the process cache, else one HGETALL."""
        cached = self._facts.get(episode_id)
        if cached is not None:
            return cached
        if not _ID.match(episode_id):
            return None
        raw = await self.redis.hgetall(episode_key(episode_id))
        return self._remember(_facts_from(episode_id, raw)) if raw else None

    async def interact(self, facts: EpisodeFacts, object_id: int, changed_json: str, changed: list[int]) -> Outcome:
        """Spend one interaction on ``object_id`` (or repeat its first observation for free), atomically;
        with a replay stream, answered once the stream holds every record granted so far (module docstring).
        ``changed``: the ids in ``changed_json`` (the record's row).

        Raises ApiError 404 (gone), 409 ``episode_closed`` or 409 ``budget_exhausted``."""
        keys = [facts.key, obs_key(facts.episode_id)]
        reply = await self._interact(keys=keys, args=[object_id, changed_json, self.idle_ttl_s])
        kind = reply[0].decode()
        if kind in {"new", "repeat"}:
            step, changed_text = _split_obs(reply[2])
            if facts.replay_stream is not None:
                await self._replay(facts, step, [facts.record(step, object_id, changed)])
            return Outcome(kind == "repeat", step, changed_text, int(reply[1]))
        if kind == "missing":
            self._facts.pop(facts.episode_id, None)
            raise not_found(facts.episode_id)
        if kind == "closed":
            raise ApiError(409, "episode_closed", f"episode {facts.episode_id} is closed")
        if facts.replay_stream is not None:
            await self._replay(facts, facts.budget, [])  # all spent: the stream holds all of them
        raise ApiError(
            409,
            "budget_exhausted",
            f"all {facts.budget} interactions of episode {facts.episode_id} are spent; "
            "repeating an object already acted on is still free",
        )

    async def _replay(self, facts: EpisodeFacts, first: int, records: list[str]) -> None:
        """Records of steps ``first, first + 1, ...`` into the episode's stream, each exactly once, after
        any granted step before ``first`` the stream lacks (rebuilt from the ``obs`` hash)."""
        assert facts.replay_stream is not None
        keys = [stream_key(facts.replay_stream), cursor_key(facts.replay_stream, facts.episode_id)]
        for _ in range(_APPEND_TRIES):
            reply = await self._append(keys=keys, args=[self.idle_ttl_s, self.replay_max_records, first, *records])
            if reply[0] == b"ok":
                return
            held = int(reply[1])
            records = await self._rebuilt(facts, held, first) + records
            first = held
        raise RuntimeError(f"the replay cursor of episode {facts.episode_id} kept moving back")

    async def _rebuilt(self, facts: EpisodeFacts, start: int, stop: int) -> list[str]:
        """The records of steps ``start .. stop - 1`` from the episode's first observations."""
        by_step: dict[int, tuple[int, str]] = {}
        for field, value in (await self.redis.hgetall(obs_key(facts.episode_id))).items():
            step, changed_text = _split_obs(value)
            by_step[step] = (int(field), changed_text)
        missing = [k for k in range(start, stop) if k not in by_step]
        if missing:  # the first script writes obs with the spending: only an expired episode lacks them
            raise not_found(facts.episode_id)
        records = []
        for step in range(start, stop):
            object_id, changed_text = by_step[step]
            changed = [change["object_id"] for change in json.loads(changed_text)]
            records.append(facts.record(step, object_id, changed))
        return records

    async def state(self, episode_id: str) -> EpisodeState | None:
        """Everything about an episode (and a refreshed TTL), or None if it is gone."""
        if not _ID.match(episode_id):
            return None
        key = episode_key(episode_id)
        async with self.redis.pipeline(transaction=True) as pipe:
            pipe.hgetall(key)
            pipe.hgetall(key + ":obs")
            pipe.expire(key, self.idle_ttl_s)
            pipe.expire(key + ":obs", self.idle_ttl_s)
            raw, obs, *_ = await pipe.execute()
        if not raw:
            self._facts.pop(episode_id, None)
            return None
        facts = _facts_from(episode_id, raw)
        if facts.replay_stream is not None:  # the cursor outlives the episode (module docstring)
            await self.redis.expire(cursor_key(facts.replay_stream, episode_id), self.idle_ttl_s)
        observations = {int(k): _split_obs(v) for k, v in obs.items()}
        return EpisodeState(facts, raw[b"status"].decode(), int(raw[b"spent"]), observations)

    async def close(self, episode_id: str) -> bool:
        """Close it (idempotent); with a replay stream, returns once the stream holds every record."""
        facts = await self.facts(episode_id)
        if facts is None:
            return False
        spent = int(await self._close(keys=[facts.key, obs_key(episode_id)], args=[self.idle_ttl_s]))
        if spent < 0:
            self._facts.pop(episode_id, None)
            return False
        if facts.replay_stream is not None:
            await self._replay(facts, spent, [])
        return True

    def _remember(self, facts: EpisodeFacts) -> EpisodeFacts:
        self._facts[facts.episode_id] = facts
        if len(self._facts) > self._facts_cache_size:
            self._facts.popitem(last=False)
        return facts


def _facts_from(episode_id: str, raw: Any) -> EpisodeFacts:
    # raw: HGETALL reply, bytes -> bytes (the client never decodes responses)
    stream = raw[b"replay_stream"].decode()
    tags = raw.get(b"replay_tags", b"").decode()
    return EpisodeFacts(
        episode_id=episode_id,
        scene_id=raw[b"scene_id"].decode(),
        owner=raw[b"owner"].decode(),
        num_objects=int(raw[b"num_objects"]),
        budget=int(raw[b"budget"]),
        replay_stream=stream or None,
        created_at=float(raw[b"created_at"]),
        replay_tags=ReplayTags.model_validate_json(tags) if tags else None,
    )
