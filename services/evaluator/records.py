"""Submissions in Redis: the record, its per-task results, the owner's index, the daily quota and the
leaderboard, so everything survives a restart of any process.

Keys, all under the evaluator's hash tag ``{sub}`` (``queue.KEYS``; one slot on Redis Cluster, since
the scripts below join a record to the quota, the indexes, the leaderboard and the queue):
- ``ifr:sub:{sub}:<id>``: the Submission JSON; every write goes through one Lua script that refuses to
  change a finished or failed record, so a submission ends once (and is counted once);
- ``ifr:sub:{sub}:<id>:tasks``: task index -> TaskResult JSON, each written once (HSETNX): a task replayed
  after a crash cannot count twice; ``ifr:sub:{sub}:<id>:episodes``: a client-mode task's env episode;
- ``ifr:sub:{sub}:all`` / ``ifr:sub:{sub}:owner:<subject>``: ids by creation time;
- ``ifr:sub:{sub}:quota:<phase>:<subject>:<YYYYMMDD>``: the ids counted against that UTC day's quota (a
  set, so a resumed submission is never counted again); an infra failure removes its id, giving the slot
  back;
- ``ifr:sub:{sub}:board:<phase>``: finished ids, by finishing time (the leaderboard ranks them).
"""

from __future__ import annotations

import hashlib
import time
import uuid
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

from pydantic import BaseModel

from services.common.redis_client import RedisClient
from services.common.schemas.submissions import TERMINAL_SUBMISSION_STATES, Submission
from services.evaluator.queue import GROUP, KEYS, STREAM

_PREFIX = KEYS
ALL = KEYS + "all"
QUOTA_TTL_S = 3 * 86400

# KEYS: record, quota set, all, owner index, queue stream. ARGV: id, record JSON, limit (-1: none),
# quota ttl, created_at, enqueue (1/0). The record, the quota slot and the queue entry are one step:
# a crash can leave none of them without the others (one hash tag: one slot, so this holds on a cluster).
_CREATE = """
if redis.call('EXISTS', KEYS[1]) == 1 then return 'exists' end
local limit = tonumber(ARGV[3])
if limit >= 0 and redis.call('SCARD', KEYS[2]) >= limit then return 'quota' end
redis.call('SET', KEYS[1], ARGV[2])
if limit >= 0 then
  redis.call('SADD', KEYS[2], ARGV[1])
  redis.call('EXPIRE', KEYS[2], ARGV[4])
end
redis.call('ZADD', KEYS[3], ARGV[5], ARGV[1])
redis.call('ZADD', KEYS[4], ARGV[5], ARGV[1])
if ARGV[6] == '1' then redis.call('XADD', KEYS[5], '*', 'submission', ARGV[1]) end
return 'created'
"""

# KEYS: record, board, quota set. ARGV: record JSON, status, failure category, finished_at, id.
_SAVE = """
local current = redis.call('GET', KEYS[1])
if not current then return 0 end
local status = cjson.decode(current)['status']
if status == 'finished' or status == 'failed' or status == 'cancelled' then return 0 end
redis.call('SET', KEYS[1], ARGV[1])
if ARGV[2] == 'finished' then redis.call('ZADD', KEYS[2], ARGV[4], ARGV[5]) end
if ARGV[2] == 'failed' and ARGV[3] == 'infra_error' then redis.call('SREM', KEYS[3], ARGV[5]) end
return 1
"""


# KEYS: record, quota set. ARGV: the record as read, the record to write, id, give the quota slot back (1/0).
# A compare-and-set: written only if nobody wrote the record since it was read.
_SWAP = """
if redis.call('GET', KEYS[1]) ~= ARGV[1] then return 0 end
redis.call('SET', KEYS[1], ARGV[2])
if ARGV[4] == '1' then redis.call('SREM', KEYS[2], ARGV[3]) end
return 1
"""
CANCEL_TTL_S = 3 * 86400


class TaskResult(BaseModel):
    """One task's outcome, scored on the server (services.common.scoring)."""

    task: int
    scene_id: str
    room_type: str
    budget_fraction: float
    num_objects: int
    interactions: int
    failed_steps: int = 0
    precision: float
    recall: float
    f1: float
    mcc: float
    evaluated_by: str = ""
    seconds: float = 0.0
    step_ms: list[float] = []  # policy_server mode: each act call's round trip, ms


@dataclass(frozen=True)
class QuotaExceeded(Exception):
    limit: int
    resets_at: datetime


def utc_day(at: float) -> str:
    return datetime.fromtimestamp(at, UTC).strftime("%Y%m%d")


def next_utc_midnight(at: float) -> datetime:
    day = datetime.fromtimestamp(at, UTC).replace(hour=0, minute=0, second=0, microsecond=0)
    return day + timedelta(days=1)


def new_submission_id(owner: str, client_id: str | None) -> str:
    """A client-chosen id lives in its owner's namespace: two participants choosing "try-1" get two
    submissions, and neither learns that the other's exists."""
    if client_id is None:
        return f"sub-{uuid.uuid4().hex[:16]}"
    return "sub-" + hashlib.sha256(f"{owner}\0{client_id}".encode()).hexdigest()[:16]


def _key(submission_id: str, *parts: str) -> str:
    return _PREFIX + ":".join([submission_id, *parts])


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def cancel_key(submission_id: str) -> str:
    return _key(submission_id, "cancel")


def tasks_key(submission_id: str) -> str:
    return _key(submission_id, "tasks")


def quota_key(phase: str, owner: str, day: str) -> str:
    return f"{_PREFIX}quota:{phase}:{owner}:{day}"


def board_key(phase: str) -> str:
    return f"{_PREFIX}board:{phase}"


class SubmissionStore:
    def __init__(self, redis: RedisClient) -> None:
        self.redis = redis
        self._create = redis.register_script(_CREATE)
        self._save = redis.register_script(_SAVE)
        self._swap = redis.register_script(_SWAP)

    async def cancel(self, submission_id: str, now: float) -> str:
        """Its owner's cancel: ``cancelled`` (it had not started: it ends now and its quota slot is given
        back; or a client-mode one that had: it ends now, the slot kept, the hidden scenes having been
        seen), ``requested`` (a policy server's evaluation is running: its worker ends it at the next task,
        the slot kept), ``ended`` (it had already ended), ``missing``."""
        for _ in range(20):  # a compare-and-set on the record: a worker's write in between means read again
            raw = await self.redis.get(_key(submission_id))
            if raw is None:
                return "missing"
            submission = Submission.model_validate_json(raw)
            if is_terminal(submission):
                return "ended"
            if submission.status == "running" and submission.mode == "policy_server":
                await self.redis.set(cancel_key(submission_id), "1", ex=CANCEL_TTL_S)
                return "requested"
            not_started = submission.status == "submitted"
            ended = submission.model_copy(update={"status": "cancelled", "finished_at": now})
            keys = [_key(submission_id), quota_key(submission.phase, submission.owner, submission.quota_day)]
            args = [raw, ended.model_dump_json(), submission_id, "1" if not_started else "0"]
            if await self._swap(keys=keys, args=args):
                return "cancelled"
        raise RuntimeError(f"submission {submission_id} kept changing while being cancelled")

    async def cancel_requested(self, submission_id: str) -> bool:
        return bool(await self.redis.exists(cancel_key(submission_id)))

    async def queue_ahead(self, submission_id: str) -> int | None:
        """How many evaluations come before this queued submission's: those running (pending entries of
        the workers' group), then the queued ones before its entry; None if it is not queued."""
        groups: Any = await self.redis.xinfo_groups(STREAM)
        group = next((g for g in groups if _text(g.get("name")) == GROUP), None)
        last = _text(group.get("last-delivered-id")) if group else "0-0"
        running = int(group.get("pending", 0)) if group else 0
        waiting: Any = await self.redis.xrange(STREAM, min=f"({last}", max="+", count=10_000)
        ids = [_text(fields[b"submission"]) for _, fields in waiting]
        if submission_id not in ids:
            return None
        before = ids[: ids.index(submission_id)]
        records = await self.redis.mget([_key(i) for i in before]) if before else []
        queued = sum(1 for r in records if r and Submission.model_validate_json(r).status == "submitted")
        return running + queued

    async def create(self, submission: Submission, daily_quota: int | None, enqueue: bool) -> tuple[Submission, bool]:
        """(record, created). An existing id returns its record (not counted again); a full quota raises
        QuotaExceeded. ``daily_quota`` None: not limited (evaluators and admins)."""
        sid = submission.submission_id
        keys = [
            _key(sid),
            quota_key(submission.phase, submission.owner, submission.quota_day),
            ALL,
            f"{_PREFIX}owner:{submission.owner}",
            STREAM,
        ]
        limit = -1 if daily_quota is None else daily_quota
        args: list[str | int | float] = [
            sid,
            submission.model_dump_json(),
            limit,
            QUOTA_TTL_S,
            submission.created_at,
            int(enqueue),
        ]
        reply = (await self._create(keys=keys, args=args)).decode()
        if reply == "quota":
            raise QuotaExceeded(limit, next_utc_midnight(submission.created_at))
        if reply == "exists":
            existing = await self.get(sid)
            assert existing is not None
            return existing, False
        return submission, True

    async def get(self, submission_id: str) -> Submission | None:
        raw = await self.redis.get(_key(submission_id))
        return Submission.model_validate_json(raw) if raw else None

    async def save(self, submission: Submission) -> bool:
        """Write the record unless it already ended; True if written. Ending it as ``finished`` puts it
        on the leaderboard; as ``failed`` with ``infra_error`` gives its quota slot back."""
        category = submission.failure.category if submission.failure else ""
        keys = [
            _key(submission.submission_id),
            board_key(submission.phase),
            quota_key(submission.phase, submission.owner, submission.quota_day),
        ]
        args: list[str | int | float] = [
            submission.model_dump_json(),
            submission.status,
            category,
            submission.finished_at or time.time(),
            submission.submission_id,
        ]
        return bool(await self._save(keys=keys, args=args))

    async def commit_task(self, submission_id: str, result: TaskResult) -> bool:
        """Record a task's result once; False if it was already recorded (a replay after a crash)."""
        return bool(await self.redis.hsetnx(tasks_key(submission_id), str(result.task), result.model_dump_json()))

    async def set_episode(self, submission_id: str, task: int, episode_id: str) -> str:
        """Record the env episode of a client-mode task once; returns the one recorded (a concurrent
        request may have won)."""
        key = _key(submission_id, "episodes")
        if await self.redis.hsetnx(key, str(task), episode_id):
            return episode_id
        return (await self.redis.hget(key, str(task))).decode()  # type: ignore[union-attr]

    async def episodes(self, submission_id: str) -> dict[int, str]:
        raw: Any = await self.redis.hgetall(_key(submission_id, "episodes"))
        return {int(k): v.decode() for k, v in raw.items()}

    async def hydrated(self, submission_id: str) -> Submission | None:
        """The record with its client-mode tasks' episodes and done flags read from their hashes (the
        record's copies can be stale when requests on two tasks race)."""
        submission = await self.get(submission_id)
        if submission is None or submission.mode != "client":
            return submission
        episodes, done = await self.episodes(submission_id), await self.task_results(submission_id)
        for task in submission.tasks:
            task.episode_id = episodes.get(task.task)
            task.done = task.task in done
        submission.tasks_done = len(done)
        return submission

    async def task_results(self, submission_id: str) -> dict[int, TaskResult]:
        raw: Any = await self.redis.hgetall(tasks_key(submission_id))
        return {int(k): TaskResult.model_validate_json(v) for k, v in raw.items()}

    async def page(self, owner: str | None, limit: int, page_token: str | None) -> tuple[list[Submission], str | None]:
        """Newest first; ``owner`` None lists everyone's. The token is the creation time to continue below."""
        index = ALL if owner is None else f"{_PREFIX}owner:{owner}"
        if page_token and not await self.redis.zcount(index, page_token, page_token):
            raise ValueError("not a token this API gave")  # a made-up time would be an empty page
        top = f"({page_token}" if page_token else "+inf"
        rows: Any = await self.redis.zrevrangebyscore(index, top, "-inf", start=0, num=limit + 1, withscores=True)
        items = [s for sid, _ in rows[:limit] if (s := await self.get(sid.decode())) is not None]
        next_token = repr(rows[limit - 1][1]) if len(rows) > limit else None
        return items, next_token

    async def finished(self, phase: str) -> list[Submission]:
        ids: Any = await self.redis.zrange(board_key(phase), 0, -1)
        items = [await self.get(i.decode()) for i in ids]
        return [s for s in items if s is not None and s.status == "finished"]

    async def counted_today(self, phase: str, owner: str, at: float) -> int:
        return int(await self.redis.scard(quota_key(phase, owner, utc_day(at))))


def is_terminal(submission: Submission) -> bool:
    return submission.status in TERMINAL_SUBMISSION_STATES
