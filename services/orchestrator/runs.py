"""Explore-train runs in Redis: the status document, the per-loop scene progress and trajectories,
the logs, and a lease so that one orchestrator process at a time drives a run.

Keys:
- ``ifr:orch:run:<id>``: the RunStatus JSON (the state machine's state; written after each step);
- ``ifr:orch:runs``: sorted set of all run ids by creation time; ``ifr:orch:runs:active``: PENDING/RUNNING;
- ``ifr:orch:run:<id>:lease``: the process driving it (expires unless renewed: a kill -9 frees it);
- ``ifr:orch:run:<id>:stop``: set when a stop was asked for (the runner's saves cannot overwrite it);
- ``ifr:orch:run:<id>:loop:<k>:scenes``: scene -> JSON {episode_id, done, interactions};
- ``ifr:orch:run:<id>:loop:<k>:traj``: scene -> the finished scene's trajectory (safetensors), written
  in the same transaction as its ``done`` so a scene is either committed whole or replayed;
- ``ifr:orch:run:<id>:logs``: list of log lines (capped).

The queue is no key of its own: it is the active runs in the order the workers take them up (``queue``):
RUNNING ones first (a run in progress is resumed before a new one starts), then PENDING ones by creation
time. A run's ``queue_position`` is computed from it on every read and never stored, so it holds across
restarts with nothing to repair: a run that no process drives (PENDING, or RUNNING with no lease) is
behind every active run before it in the queue.
"""

from __future__ import annotations

import json
import time
import uuid
from dataclasses import dataclass
from typing import Any

from redis.asyncio import Redis

from services.common.schemas.runs import ACTIVE_RUN_STATES, RunRequest, RunStatus

_PREFIX = "ifr:orch:run:"
ALL_RUNS = "ifr:orch:runs"
ACTIVE_RUNS = "ifr:orch:runs:active"
MAX_LOG_LINES = 5000

# KEYS: lease. ARGV: token, ttl ms. Take a free lease or renew our own.
_LEASE = """
local holder = redis.call('GET', KEYS[1])
if holder and holder ~= ARGV[1] then return 0 end
redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[2])
return 1
"""


@dataclass(frozen=True)
class SceneProgress:
    episode_id: str
    done: bool = False
    interactions: int = 0


def _key(run_id: str, *parts: object) -> str:
    return _PREFIX + ":".join([run_id, *map(str, parts)])


class RunStore:
    def __init__(self, redis: Redis) -> None:
        self.redis = redis
        self._lease = redis.register_script(_LEASE)

    async def create(self, request: RunRequest, owner: str) -> tuple[RunStatus, bool]:
        """(status, created): a known client-chosen id returns the existing run."""
        run_id = request.run_id or f"run-{uuid.uuid4().hex[:12]}"
        status = RunStatus(
            run_id=run_id,
            owner=owner,
            status="PENDING",
            request=request.model_copy(update={"run_id": run_id}),
            created_at=time.time(),
            replay_stream=f"run.{run_id}",
        )
        if not await self.redis.set(_key(run_id), status.model_dump_json(), nx=True):
            existing = await self.get(run_id)
            assert existing is not None
            return existing, False
        async with self.redis.pipeline(transaction=True) as pipe:
            pipe.zadd(ALL_RUNS, {run_id: status.created_at})
            pipe.sadd(ACTIVE_RUNS, run_id)
            await pipe.execute()
        return status, True

    async def get(self, run_id: str) -> RunStatus | None:
        raw = await self.redis.get(_key(run_id))
        return RunStatus.model_validate_json(raw) if raw else None

    async def save(self, status: RunStatus) -> None:
        async with self.redis.pipeline(transaction=True) as pipe:
            pipe.set(_key(status.run_id), status.model_dump_json(exclude={"queue_position"}))
            if status.status in ACTIVE_RUN_STATES:
                pipe.sadd(ACTIVE_RUNS, status.run_id)
            else:
                pipe.srem(ACTIVE_RUNS, status.run_id)
            await pipe.execute()

    async def recent(self, limit: int = 50) -> list[RunStatus]:
        ids: Any = await self.redis.zrevrange(ALL_RUNS, 0, limit - 1)
        runs = [await self.get(i.decode()) for i in ids]
        return [r for r in runs if r is not None]

    async def active(self) -> list[str]:
        ids: Any = await self.redis.smembers(ACTIVE_RUNS)
        return sorted(i.decode() for i in ids)

    async def queue(self) -> list[RunStatus]:
        """The active runs in the order the workers take them up: RUNNING first, then PENDING, each
        by creation time."""
        ids = await self.active()
        raws: Any = await self.redis.mget([_key(i) for i in ids]) if ids else []
        runs = [RunStatus.model_validate_json(raw) for raw in raws if raw]
        runs = [r for r in runs if r.status in ACTIVE_RUN_STATES]
        return sorted(runs, key=lambda r: (r.status != "RUNNING", r.created_at, r.run_id))

    async def queue_positions(self) -> dict[str, int]:
        """run id -> how many active runs are ahead of it, for each run that waits for a worker:
        PENDING ones, and RUNNING ones no process holds the lease of."""
        queue = await self.queue()
        async with self.redis.pipeline(transaction=False) as pipe:
            for run in queue:
                pipe.exists(_key(run.run_id, "lease"))
            leased = await pipe.execute() if queue else []
        return {
            run.run_id: ahead
            for ahead, (run, held) in enumerate(zip(queue, leased, strict=True))
            if run.status == "PENDING" or not held
        }

    async def request_stop(self, run_id: str) -> None:
        # a flag of its own, so the runner's next save of the status cannot overwrite it
        await self.redis.set(_key(run_id, "stop"), "1")

    async def stop_requested(self, run_id: str) -> bool:
        return bool(await self.redis.exists(_key(run_id, "stop")))

    async def take_lease(self, run_id: str, token: str, ttl_s: float) -> bool:
        return bool(await self._lease(keys=[_key(run_id, "lease")], args=[token, int(ttl_s * 1000)]))

    async def release_lease(self, run_id: str, token: str) -> None:
        if (await self.redis.get(_key(run_id, "lease"))) == token.encode():
            await self.redis.delete(_key(run_id, "lease"))

    async def log(self, run_id: str, line: str) -> None:
        stamp = time.strftime("%H:%M:%S", time.gmtime())
        async with self.redis.pipeline(transaction=False) as pipe:
            pipe.rpush(_key(run_id, "logs"), f"{stamp} {line}")
            pipe.ltrim(_key(run_id, "logs"), -MAX_LOG_LINES, -1)
            await pipe.execute()

    async def logs(self, run_id: str) -> str:
        lines: Any = await self.redis.lrange(_key(run_id, "logs"), 0, -1)
        return "\n".join(line.decode() for line in lines)

    # --- one loop's scenes ---
    async def scenes(self, run_id: str, loop: int) -> dict[str, SceneProgress]:
        raw: Any = await self.redis.hgetall(_key(run_id, "loop", loop, "scenes"))
        return {k.decode(): SceneProgress(**json.loads(v)) for k, v in raw.items()}

    async def start_scene(self, run_id: str, loop: int, scene_id: str, episode_id: str) -> None:
        value = json.dumps(SceneProgress(episode_id).__dict__)
        await self.redis.hset(_key(run_id, "loop", loop, "scenes"), scene_id, value)

    async def commit_scene(self, run_id: str, loop: int, scene_id: str, progress: SceneProgress, traj: bytes) -> None:
        async with self.redis.pipeline(transaction=True) as pipe:
            pipe.hset(_key(run_id, "loop", loop, "traj"), scene_id, traj)
            pipe.hset(_key(run_id, "loop", loop, "scenes"), scene_id, json.dumps(progress.__dict__))
            await pipe.execute()

    async def trajectories(self, run_id: str, loop: int) -> dict[str, bytes]:
        raw: Any = await self.redis.hgetall(_key(run_id, "loop", loop, "traj"))
        return {k.decode(): v for k, v in raw.items()}

    async def drop_trajectories(self, run_id: str, loop: int) -> None:
        await self.redis.delete(_key(run_id, "loop", loop, "traj"))
