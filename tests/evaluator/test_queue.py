"""The evaluation queue's claim keeper, on a real Redis: it keeps a worker's entry fresh while the
block runs, and after the block it is gone, whether the block ended or was cancelled (a renewer
that outlived its submission once held the CI's worker forever).

On a database of its own of the test Redis: the evaluator service this package starts reads the queue of
database 0 (an entry written there would be taken by its workers, and a flush would drop their group)."""

from __future__ import annotations

import asyncio

import pytest
import redis as redis_sync

from services.common.redis_client import open_redis
from services.evaluator.queue import GROUP, STREAM, EvaluationQueue

EVERY_S = 0.05


@pytest.fixture
def queue_redis_url(redis_server) -> str:  # noqa: ANN001
    """Database 1 of the test Redis, empty."""
    url = redis_server.url.rsplit("/", 1)[0] + "/1"
    client = redis_sync.Redis.from_url(url)
    client.flushdb()
    client.close()
    return url


async def _idle_ms(queue: EvaluationQueue, entry_id: str) -> int:
    rows = await queue.redis.xpending_range(STREAM, GROUP, min=entry_id, max=entry_id, count=1)
    return int(rows[0]["time_since_delivered"])


def test_kept_renews_the_claim_only_while_its_block_runs(queue_redis_url: str) -> None:
    async def scenario() -> tuple[int, int, bool, set[asyncio.Task]]:
        redis = open_redis(queue_redis_url)
        queue = EvaluationQueue(redis, "worker-a", claim_idle_s=1.0)
        await queue.ensure_group()
        await redis.xadd(STREAM, {"submission": "sub-kept"})
        delivery = await queue.next(0.1)
        assert delivery is not None and not delivery.reclaimed
        async with queue.kept(delivery.entry_id, EVERY_S):
            await asyncio.sleep(0.5)
            inside = await _idle_ms(queue, delivery.entry_id)

        entered = asyncio.Event()

        async def cancelled_mid_block() -> None:
            async with queue.kept(delivery.entry_id, EVERY_S):
                entered.set()
                await asyncio.sleep(10)

        block = asyncio.create_task(cancelled_mid_block())
        await asyncio.wait_for(entered.wait(), 5)  # cancelled inside the block, its renewer running
        await asyncio.sleep(2 * EVERY_S)  # (a renewal or two in between)
        block.cancel()
        await asyncio.wait({block}, timeout=2)
        await asyncio.sleep(0.5)
        after = await _idle_ms(queue, delivery.entry_id)
        left = asyncio.all_tasks() - {asyncio.current_task()}
        # another worker takes the entry over once it is idle for the claim time
        other = EvaluationQueue(redis, "worker-b", claim_idle_s=0.4)
        taken = await other.next(0.1)
        await redis.aclose()
        return inside, after, taken is not None and taken.reclaimed, left

    inside, after, taken_over, left = asyncio.run(scenario())
    assert inside < 250  # renewed every 50 ms while the block ran
    assert after >= 450  # and no longer once it was cancelled
    assert not left  # no renewer outlives its block
    assert taken_over
