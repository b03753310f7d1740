"""Job records in Redis: one hash per job, an index sorted by creation time, a capped log list.

    ifr:model:job:<id>        hash: request, base, owner, status, message, created_at, started_at,
                              finished_at, stop_requested, progress, history, result_version, runner,
                              replay_upto, replay_records, replay_acknowledged (what a SUCCEEDED job used)
    ifr:model:jobs            zset: job id -> created_at (listing, and the order jobs run in)
    ifr:model:job:<id>:logs   list of log lines (the last LOG_LINES)
    ifr:model:runner:<id>     a runner's heartbeat (expires when its process is gone)

Status changes go through one compare-and-set script, so a stop racing a start (or a worker's end)
can never resurrect a finished job or leave one RUNNING after it ended.
"""

from __future__ import annotations

import json
import time
from typing import Any

from redis.asyncio import Redis

from services.common.schemas.models import EpochProgress, JobRequest, JobStatus

INDEX = "ifr:model:jobs"
LOG_LINES = 5000

_CREATE = """
if redis.call('EXISTS', KEYS[1]) == 1 then return 0 end
redis.call('HSET', KEYS[1], unpack(ARGV, 3))
redis.call('ZADD', KEYS[2], ARGV[1], ARGV[2])
return 1
"""

# ARGV[1]: JSON list of states allowed to change; ARGV[2]: the new state; ARGV[3..]: field, value pairs
_TRANSITION = """
local cur = redis.call('HGET', KEYS[1], 'status')
if not cur then return 0 end
for _, s in ipairs(cjson.decode(ARGV[1])) do
  if s == cur then
    redis.call('HSET', KEYS[1], 'status', ARGV[2], unpack(ARGV, 3))
    return 1
  end
end
return 0
"""


def job_key(job_id: str) -> str:
    return f"ifr:model:job:{job_id}"


def _text(value: Any) -> str | None:
    return value.decode() if isinstance(value, bytes) else value


class JobRecords:
    def __init__(self, redis: Redis) -> None:
        self.redis = redis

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
        created = await self.redis.eval(_CREATE, 2, job_key(job_id), INDEX, repr(now), job_id, *flat)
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
        done = await self.redis.eval(_TRANSITION, 1, job_key(job_id), json.dumps(allowed), status, *flat)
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

    async def ids(self, start: int = 0, count: int = -1) -> list[str]:
        """Job ids oldest first."""
        stop = -1 if count < 0 else start + count - 1
        return [_text(x) or "" for x in await self.redis.zrange(INDEX, start, stop)]

    async def with_status(self, status: str) -> list[str]:
        """Ids of jobs in ``status``, oldest first (a scan of the index; job counts are small)."""
        out = []
        for job_id in await self.ids():
            if _text(await self.redis.hget(job_key(job_id), "status")) == status:
                out.append(job_id)
        return out
