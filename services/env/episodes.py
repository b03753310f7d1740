"""Episode state, kept in Redis only, so any replica serves any episode and a restart loses none.

Keys (all expire together after the idle TTL, refreshed on every use):
- ``ifr:env:episode:<id>``: hash of the episode's facts plus ``status`` and ``spent``;
- ``ifr:env:episode:<id>:obs``: hash ``object id -> "<step>:<changed JSON>"``, the first observation
  of each object acted on.

The budget check, the spending, the history append and (when the episode names a replay stream) the
XADD of the replay record are ONE Lua script: concurrent requests can never spend more than the budget,
and no interaction is ever granted without its replay record. A process-local cache holds only facts
that never change after creation (scene, owner, budget), so it cannot go stale across replicas.
"""

from __future__ import annotations

import re
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from redis.asyncio import Redis
from redis.typing import EncodableT, FieldT

from services.common.errors import ApiError
from services.common.replay import REPLAY_MAX_RECORDS, ReplayRecord, ReplayTags, stream_key

_PREFIX = "ifr:env:episode:"
# ids are str(uuid4()); anything else is unknown, and must never reach a key name (``<id>:obs``!)
_ID = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")

# KEYS: meta, obs[, replay stream]. ARGV: object id, changed JSON, ttl[, record head, record tail,
# the stream's retention in records (approximate MAXLEN)].
# The record's step is only known here, so the caller sends the JSON split around it.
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
if KEYS[3] then
  redis.call('XADD', KEYS[3], 'MAXLEN', '~', ARGV[6], '*', 'record', ARGV[4] .. spent .. ARGV[5])
end
return {'new', budget - spent - 1, spent .. ':' .. ARGV[2]}
"""

# KEYS: meta, obs. ARGV: ttl. Closing never recreates an expired episode.
_CLOSE = """
if redis.call('EXISTS', KEYS[1]) == 0 then return 0 end
redis.call('HSET', KEYS[1], 'status', 'closed')
redis.call('EXPIRE', KEYS[1], ARGV[1])
redis.call('EXPIRE', KEYS[2], ARGV[1])
return 1
"""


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
        return _PREFIX + self.episode_id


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
        redis: Redis,
        idle_ttl_s: int,
        facts_cache_size: int = 10_000,
        replay_max_records: int = REPLAY_MAX_RECORDS,
    ) -> None:
        self.redis = redis
        self.idle_ttl_s = idle_ttl_s
        self.replay_max_records = replay_max_records
        self._interact = redis.register_script(_INTERACT)
        self._close = redis.register_script(_CLOSE)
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

    async def facts(self, episode_id: str) -> EpisodeFacts | None:
        """The episode's fixed facts: from the process cache, else one HGETALL."""
        cached = self._facts.get(episode_id)
        if cached is not None:
            return cached
        if not _ID.match(episode_id):
            return None
        raw = await self.redis.hgetall(_PREFIX + episode_id)
        return self._remember(_facts_from(episode_id, raw)) if raw else None

    async def interact(
        self, facts: EpisodeFacts, object_id: int, changed_json: str, record: ReplayRecord | None
    ) -> Outcome:
        """Spend one interaction on ``object_id`` (or repeat its first observation for free), atomically.

        Raises ApiError 404 (gone), 409 ``episode_closed`` or 409 ``budget_exhausted``."""
        keys = [facts.key, facts.key + ":obs"]
        args: list[Any] = [object_id, changed_json, self.idle_ttl_s]
        if facts.replay_stream is not None and record is not None:
            keys.append(stream_key(facts.replay_stream))
            text = record.model_dump_json(exclude={"step"})
            args += [text[:-1] + ',"step":', "}", self.replay_max_records]
        reply = await self._interact(keys=keys, args=args)
        kind = reply[0].decode()
        if kind in {"new", "repeat"}:
            step, changed = _split_obs(reply[2])
            return Outcome(kind == "repeat", step, changed, int(reply[1]))
        if kind == "missing":
            self._facts.pop(facts.episode_id, None)
            raise not_found(facts.episode_id)
        if kind == "closed":
            raise ApiError(409, "episode_closed", f"episode {facts.episode_id} is closed")
        raise ApiError(
            409,
            "budget_exhausted",
            f"all {facts.budget} interactions of episode {facts.episode_id} are spent; "
            "repeating an object already acted on is still free",
        )

    async def state(self, episode_id: str) -> EpisodeState | None:
        """Everything about an episode (and a refreshed TTL), or None if it is gone."""
        if not _ID.match(episode_id):
            return None
        key = _PREFIX + episode_id
        async with self.redis.pipeline(transaction=True) as pipe:
            pipe.hgetall(key)
            pipe.hgetall(key + ":obs")
            pipe.expire(key, self.idle_ttl_s)
            pipe.expire(key + ":obs", self.idle_ttl_s)
            raw, obs, *_ = await pipe.execute()
        if not raw:
            self._facts.pop(episode_id, None)
            return None
        observations = {int(k): _split_obs(v) for k, v in obs.items()}
        return EpisodeState(_facts_from(episode_id, raw), raw[b"status"].decode(), int(raw[b"spent"]), observations)

    async def close(self, episode_id: str) -> bool:
        if not _ID.match(episode_id):
            return False
        key = _PREFIX + episode_id
        return bool(await self._close(keys=[key, key + ":obs"], args=[self.idle_ttl_s]))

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
