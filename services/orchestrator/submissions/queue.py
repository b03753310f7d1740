"""The evaluation queue: a Redis Stream read by the consumer group ``ifr:sub:evaluators``. Each worker
(an orchestrator process, or ``python -m services.orchestrator.submissions`` on another machine) is
one consumer: more workers take more submissions, with no other change.

An entry stays pending until its worker acknowledges it, after the submission ended. A worker renews
its claim while it evaluates (``kept``: XCLAIM of its own entry resets the idle time); an entry idle for longer
than ``claim_idle_s`` belongs to a worker that died, and the next worker to look takes it over with
XAUTOCLAIM and resumes the submission from its committed tasks.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

from redis.asyncio import Redis
from redis.exceptions import ResponseError

STREAM = "ifr:sub:queue"
GROUP = "ifr:sub:evaluators"


@dataclass(frozen=True)
class Delivery:
    entry_id: str
    submission_id: str
    reclaimed: bool  # taken over from a worker that stopped renewing it


class EvaluationQueue:
    def __init__(self, redis: Redis, consumer: str, claim_idle_s: float) -> None:
        self.redis = redis
        self.consumer = consumer
        self.claim_idle_ms = int(claim_idle_s * 1000)

    async def ensure_group(self) -> None:
        try:
            await self.redis.xgroup_create(STREAM, GROUP, id="0", mkstream=True)
        except ResponseError as exc:
            if "BUSYGROUP" not in str(exc):
                raise

    async def next(self, block_s: float) -> Delivery | None:
        """An abandoned entry if there is one, else a new one (waiting up to ``block_s``)."""
        reply: Any = await self.redis.xautoclaim(
            STREAM, GROUP, self.consumer, min_idle_time=self.claim_idle_ms, start_id="0-0", count=1
        )
        claimed = reply[1] if reply else []
        for entry_id, fields in claimed:
            if fields:  # an entry deleted from the stream comes back without fields
                return Delivery(entry_id.decode(), fields[b"submission"].decode(), True)
            await self.ack(entry_id.decode())
        read: Any = await self.redis.xreadgroup(
            GROUP, self.consumer, {STREAM: ">"}, count=1, block=max(1, int(block_s * 1000))
        )
        for _, entries in read or []:
            for entry_id, fields in entries:
                return Delivery(entry_id.decode(), fields[b"submission"].decode(), False)
        return None

    async def renew(self, entry_id: str) -> None:
        await self.redis.xclaim(STREAM, GROUP, self.consumer, min_idle_time=0, message_ids=[entry_id], justid=True)

    @contextlib.asynccontextmanager
    async def kept(self, entry_id: str, every_s: float) -> AsyncIterator[None]:
        """Renews this consumer's claim on ``entry_id`` every ``every_s`` while the block runs.

        The renewer is stopped by an event, never cancelled: a cancel that lands while redis-py sends
        the XCLAIM can be lost on Python 3.11 (services/common/tasks.py), and a renewer that outlived
        its block once kept the worker waiting for it forever. A failed renewal is retried at the
        next tick: if Redis stays away, the entry goes idle and another worker takes it over."""
        done = asyncio.Event()

        async def renew() -> None:
            while True:
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(done.wait(), every_s)
                if done.is_set():
                    return
                with contextlib.suppress(Exception):
                    await self.renew(entry_id)

        renewer = asyncio.create_task(renew())
        try:
            yield
        finally:
            done.set()
            await asyncio.wait({renewer})  # at most one XCLAIM in flight; a cancel of ours still propagates

    async def ack(self, entry_id: str) -> None:
        await self.redis.xack(STREAM, GROUP, entry_id)
