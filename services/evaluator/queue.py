"""The evaluation queue: a Redis Stream ``ifr:sub:{sub}:queue`` read by the consumer group ``ifr:sub:evaluators``
(a group name, not a key). Each worker
(one of the evaluator service's, or of ``python -m services.evaluator.standalone`` on another machine)
is one consumer: more workers take more submissions, with no other change.

An entry stays pending until its worker acknowledges it, after the submission ended. A worker renews
its claim while it evaluates (``kept``: XCLAIM of its own entry resets the idle time); an entry idle for longer
than ``claim_idle_s`` belongs to a worker that died, and the next worker to look takes it over with
XAUTOCLAIM and resumes the submission from its committed tasks.

Fairness between participants: a participant has at most one submission evaluated at a time (its slot,
``ifr:sub:{sub}:running:<owner>``, held and renewed like the claim). A worker that takes an entry whose owner's
slot is held moves it to the back of the queue and takes the next, so a participant with slow policies
holds one worker, never all of them.

Every evaluator key starts with ``KEYS`` (hash tag ``{sub}``): a submission's creation writes its
record, its quota slot and its queue entry in one script (``records.py``), so on Redis Cluster they
must share a slot; the evaluator's traffic is a few commands per task, one slot's worth.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

from redis.exceptions import ResponseError

from services.common.redis_client import RedisClient

KEYS = "ifr:sub:{sub}:"
STREAM = KEYS + "queue"
GROUP = "ifr:sub:evaluators"
_SLOT = KEYS + "running:"

# KEYS[1] stream; ARGV: group, entry id, submission id. The entry goes to the back: added anew, then
# acknowledged and deleted, in one step (a crash in between can neither lose it nor queue it twice)
_DEFER = """
redis.call('XADD', KEYS[1], '*', 'submission', ARGV[3])
redis.call('XACK', KEYS[1], ARGV[1], ARGV[2])
redis.call('XDEL', KEYS[1], ARGV[2])
return 1
"""
# KEYS[1] slot; ARGV: holder, ttl ms. Taken when free or already this holder's (a resumed submission)
_TAKE = """
local holder = redis.call('GET', KEYS[1])
if holder and holder ~= ARGV[1] then return 0 end
redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[2])
return 1
"""
_GIVE_BACK = """
if redis.call('GET', KEYS[1]) == ARGV[1] then return redis.call('DEL', KEYS[1]) end
return 0
"""


def untagged_key(key: str) -> str | None:
    """An evaluator key as named before the hash tag (``ifr:sub:<rest>``): its name now, else None."""
    rest = key.removeprefix("ifr:sub:")
    return None if rest == key or "{" in rest else KEYS + rest


@dataclass(frozen=True)
class Delivery:
    entry_id: str
    submission_id: str
    reclaimed: bool  # taken over from a worker that stopped renewing it


class EvaluationQueue:
    def __init__(self, redis: RedisClient, consumer: str, claim_idle_s: float) -> None:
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

    async def take_slot(self, owner: str, submission_id: str) -> bool:
        """The owner's one evaluation slot for ``submission_id``; False while another of its submissions holds it.
        The slot expires as a claim does, so a dead worker's slot frees itself."""
        taken: Any = await self.redis.eval(_TAKE, 1, _SLOT + owner, submission_id, self.claim_idle_ms)
        return bool(taken)

    async def give_back_slot(self, owner: str, submission_id: str) -> None:
        await self.redis.eval(_GIVE_BACK, 1, _SLOT + owner, submission_id)

    async def defer(self, delivery: Delivery) -> None:
        """To the back of the queue: its owner has a submission being evaluated."""
        await self.redis.eval(_DEFER, 1, STREAM, GROUP, delivery.entry_id, delivery.submission_id)

    @contextlib.asynccontextmanager
    async def kept(self, entry_id: str, every_s: float, slot: tuple[str, str] | None = None) -> AsyncIterator[None]:
        """Renews this consumer's claim on ``entry_id`` (and the owner's ``slot``: owner, submission id)
        every ``every_s`` while the block runs.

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
                    if slot is not None:
                        await self.take_slot(*slot)

        renewer = asyncio.create_task(renew())
        try:
            yield
        finally:
            done.set()
            await asyncio.wait({renewer})  # at most one XCLAIM in flight; a cancel of ours still propagates

    async def ack(self, entry_id: str) -> None:
        await self.redis.xack(STREAM, GROUP, entry_id)
