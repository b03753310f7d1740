"""Job records in Redis: one hash per job, an index sorted by creation time, a capped log list.

    ifr:model:{jobs}:job:<id>       hash: request, base, owner, status, message, created_at, started_at,
                                    finished_at, stop_requested, progress, history, result_version, runner,
                                    replay_upto, replay_records, replay_acknowledged (what a SUCCEEDED job used)
    ifr:model:{jobs}                zset: job id -> created_at (listing, and the order jobs run in)
    ifr:model:{jobs}:active         zset: the PENDING and RUNNING ones only, so the runner's once-a-second
                                    look for work costs one command however many jobs have finished
    ifr:model:{jobs}:job:<id>:logs  list of log lines (the last LOG_LINES)
    ifr:model:runner:<id>           a runner's heartbeat (expires when its process is gone; used alone)

Status changes go through one compare-and-set script, so a stop racing a start (or a worker's end)
can never resurrect a finished job or leave one RUNNING after it ended. A job that ends expires
(record and logs) after ``retention_s``; the indexes drop it when they next meet it.

Every job key shares the hash tag ``{jobs}``: the create script writes a record and both indexes, and
the transition script a record, its logs' expiry and the active index, each in one atomic step, which
on Redis Cluster needs them in one slot. Jobs are few (each trains for minutes to hours), so the one
slot they share is never the bottleneck; splitting them would trade the atomic create (no record
without its index entries, which the runner finds work by) for a repair protocol.
"""

from __future__ import annotations

import json
import time
from typing import Any

from services.common.redis_client import RedisClient
from services.common.schemas.models import EpochProgress, JobRequest, JobStatus

INDEX = "ifr:model:{jobs}"
ACTIVE = "ifr:model:{jobs}:active"
LOG_LINES = 5000
JOB_RETENTION_S = 30 * 86400
ACTIVE_STATES = ("PENDING", "RUNNING")

_CREATE = """
if redis.call('EXISTS', KEYS[1]) == 1 then return 0 end
redis.call('HSET', KEYS[1], unpack(ARGV, 3))
redis.call('ZADD', KEYS[2], ARGV[1], ARGV[2])
redis.call('ZADD', KEYS[3], ARGV[1], ARGV[2])
return 1
"""

# KEYS: job hash, logs, active index. ARGV[1]: JSON list of states allowed to change; ARGV[2]: the new
# state; ARGV[3]: job id; ARGV[4]: retention (s) once terminal; ARGV[5..]: field, value pairs
_TRANSITION = """
local cur = redis.call('HGET', KEYS[1], 'status')
if not cur then return 0 end
for _, s in ipairs(cjson.decode(ARGV[1])) do
  if s == cur then
    redis.call('HSET', KEYS[1], 'status', ARGV[2], unpack(ARGV, 5))
    if ARGV[2] ~= 'PENDING' and ARGV[2] ~= 'RUNNING' then
      redis.call('ZREM', KEYS[3], ARGV[3])
      redis.call('EXPIRE', KEYS[1], ARGV[4])
      redis.call('EXPIRE', KEYS[2], ARGV[4])
    end
    return 1
  end
end
return 0
"""


def job_key(job_id: str) -> str:
    return f"{INDEX}:job:{job_id}"


def untagged_job_key(key: str) -> str | None:
    """A job key as named before the hash tags (``ifr:model:job:<id>[:logs]``, ``ifr:model:jobs[:active]``):
    its name now, else None."""
    if key in {"ifr:model:jobs", "ifr:model:jobs:active"}:
        return INDEX + key.removeprefix("ifr:model:jobs")
    rest = key.removeprefix("ifr:model:job:")
    return None if rest == key or "{" in rest else job_key(rest)


def _text(value: Any) -> str | None:
    return value.decode() if isinstance(value, bytes) else value


class JobRecords:
    def __init__(self, redis: RedisClient, retention_s: float = JOB_RETENTION_S) -> None:
        self.redis = redis
        self.retention_s = retention_s
        self._active_checked = False

    async def create(self, job_id: str, owner: str, request: JobRequest, base: str | None) -> bool:
        """Record a PENDING job; False if the id is taken (the caller decides idempotent or 409)."""
        now = time.time()
        fields = {
            "request": request.model_dump_json(),
            "base": base or "",
            "owner": owner,
            "status": "PENDING",
            "created_at": repr(now),
            "stop_requested": "0",
            "history": "[]",
        }
        flat = [x for kv in fields.items() for x in kv]
        created = await self.redis.eval(_CREATE, 3, job_key(job_id), INDEX, ACTIVE, repr(now), job_id, *flat)
        return bool(created)

    async def raw(self, job_id: str) -> dict[str, str] | None:
        data = await self.redis.hgetall(job_key(job_id))
        if not data:
            return None
        return {_text(k) or "": _text(v) or "" for k, v in data.items()}

    async def get(self, job_id: str) -> JobStatus | None:
        data = await self.raw(job_id)
        return None if data is None else self._status(job_id, data)

    @staticmethod
    def _status(job_id: str, data: dict[str, str]) -> JobStatus:
        progress = json.loads(data["progress"]) if data.get("progress") else None
        return JobStatus(
            job_id=job_id,
            owner=data["owner"],
            status=data["status"],  # type: ignore[arg-type]
            message=data.get("message") or None,
            request=JobRequest.model_validate_json(data["request"]),
            created_at=float(data["created_at"]),
            started_at=float(data["started_at"]) if data.get("started_at") else None,
            finished_at=float(data["finished_at"]) if data.get("finished_at") else None,
            stop_requested=data.get("stop_requested") == "1",
            progress=EpochProgress(**progress) if progress else None,
            history=[EpochProgress(**h) for h in json.loads(data.get("history") or "[]")],
            result_version=data.get("result_version") or None,
            version=data.get("result_version") or None,
            replay_upto=data.get("replay_upto") or None,
            replay_records=int(data["replay_records"]) if data.get("replay_records") else None,
            replay_acknowledged=int(data["replay_acknowledged"]) if data.get("replay_acknowledged") else None,
        )

    async def transition(self, job_id: str, allowed: list[str], status: str, **fields: str) -> bool:
        flat = [x for kv in fields.items() for x in kv]
        keys = (job_key(job_id), job_key(job_id) + ":logs", ACTIVE)
        args = (json.dumps(allowed), status, job_id, int(self.retention_s))
        done = await self.redis.eval(_TRANSITION, 3, *keys, *args, *flat)
        return bool(done)

    async def finish(self, job_id: str, status: str, message: str = "", **fields: str) -> bool:
        """RUNNING/PENDING -> a terminal state, once."""
        return await self.transition(
            job_id, ["PENDING", "RUNNING"], status, message=message, finished_at=repr(time.time()), **fields
        )

    async def record_epoch(self, job_id: str, progress: EpochProgress) -> None:
        data = await self.raw(job_id)
        history = json.loads(data.get("history") or "[]") if data else []
        history.append(progress.model_dump())
        await self.redis.hset(
            job_key(job_id), mapping={"progress": progress.model_dump_json(), "history": json.dumps(history)}
        )

    async def heartbeat(self, runner: str, ttl_s: float) -> None:
        await self.redis.set(f"ifr:model:runner:{runner}", "1", px=int(ttl_s * 1000))

    async def runner_alive(self, runner: str) -> bool:
        return bool(await self.redis.exists(f"ifr:model:runner:{runner}"))

    async def request_stop(self, job_id: str) -> None:
        await self.redis.hset(job_key(job_id), "stop_requested", "1")

    async def append_log(self, job_id: str, *lines: str) -> None:
        if not lines:
            return
        key = job_key(job_id) + ":logs"
        async with self.redis.pipeline(transaction=False) as pipe:
            pipe.rpush(key, *lines)
            pipe.ltrim(key, -LOG_LINES, -1)
            await pipe.execute()

    async def logs(self, job_id: str) -> str:
        lines = await self.redis.lrange(job_key(job_id) + ":logs", 0, -1)
        return "".join(f"{_text(line)}\n" for line in lines)

    async def ids(self, start: int = 0, count: int = -1, index: str = INDEX) -> list[str]:
        """Job ids oldest first; ids of expired records are dropped from the index as they are met."""
        stop = -1 if count < 0 else start + count - 1
        ids = [_text(x) or "" for x in await self.redis.zrange(index, start, stop)]
        if not ids:
            return ids
        async with self.redis.pipeline(transaction=False) as pipe:
            for job_id in ids:
                pipe.exists(job_key(job_id))
            present = await pipe.execute()
        gone = [job_id for job_id, there in zip(ids, present, strict=True) if not there]
        if gone:
            await self.redis.zrem(index, *gone)
        return [job_id for job_id, there in zip(ids, present, strict=True) if there]

    async def with_status(self, status: str) -> list[str]:
        """Ids of jobs in ``status``, oldest first. PENDING and RUNNING read the active index (a few
        ids, whatever the history); terminal states scan every record (listing only)."""
        if status in ACTIVE_STATES:
            await self._index_active_once()
        candidates = await self.ids(index=ACTIVE if status in ACTIVE_STATES else INDEX)
        if not candidates:
            return []
        async with self.redis.pipeline(transaction=False) as pipe:
            for job_id in candidates:
                pipe.hget(job_key(job_id), "status")
            statuses = await pipe.execute()
        return [job_id for job_id, s in zip(candidates, statuses, strict=True) if _text(s) == status]

    async def _index_active_once(self) -> None:
        # records written before the active index existed: index them once, on the first look
        if self._active_checked:
            return
        self._active_checked = True
        if await self.redis.exists(ACTIVE) or not await self.redis.exists(INDEX):
            return
        for job_id in await self.ids():
            data = await self.raw(job_id) or {}
            if data.get("status") in ACTIVE_STATES:
                await self.redis.zadd(ACTIVE, {job_id: float(data.get("created_at") or 0)})
