"""Job records: the runner's look for work costs a few Redis commands however many jobs have finished
(119 finished jobs used to cost 141 commands a second at idle), and finished jobs expire."""

from __future__ import annotations

import asyncio
import time

from services.common.redis_client import open_redis
from services.common.schemas.models import JobRequest
from services.model.jobs.records import INDEX, JobRecords, job_key

TINY = {"preset": "tiny"}


def _commands(info: dict) -> int:
    return int(info["total_commands_processed"])


def test_looking_for_work_does_not_scan_finished_jobs(redis_url: str) -> None:
    async def scenario() -> tuple[int, list[str], list[str], float]:
        redis = open_redis(redis_url)
        records = JobRecords(redis, retention_s=3600)
        for k in range(119):
            request = JobRequest(job_id=f"j{k}", kind="br", replay_stream="x", net_config=TINY)
            await records.create(f"j{k}", "judge", request, None)
            await records.finish(f"j{k}", "SUCCEEDED")
        waiting = JobRequest(job_id="waiting", kind="br", replay_stream="x", net_config=TINY)
        await records.create("waiting", "judge", waiting, None)
        await records.with_status("PENDING")  # the once-only check of the active index
        before = _commands(await redis.info("stats"))
        pending = await records.with_status("PENDING")
        cost = _commands(await redis.info("stats")) - before - 1  # the INFO itself counts once
        finished = await records.with_status("SUCCEEDED")
        ttl = await redis.ttl(job_key("j0"))
        await redis.aclose()
        return cost, pending, finished, ttl

    cost, pending, finished, ttl = asyncio.run(scenario())
    assert pending == ["waiting"]
    assert cost <= 4, f"{cost} Redis commands to find one pending job among 120"
    assert len(finished) == 119
    assert 3500 < ttl <= 3600  # a finished job's record expires after the retention


def test_expired_records_leave_the_listing(redis_url: str) -> None:
    async def scenario() -> list[str]:
        redis = open_redis(redis_url)
        records = JobRecords(redis, retention_s=1)
        for job_id in ("old", "new"):
            await records.create(
                job_id, "judge", JobRequest(job_id=job_id, kind="br", replay_stream="x", net_config=TINY), None
            )
        await records.finish("old", "FAILED", "gone soon")
        deadline = time.monotonic() + 5
        while await redis.exists(job_key("old")) and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        ids = await records.ids()
        still_indexed = await redis.zrange(INDEX, 0, -1)
        await redis.aclose()
        return [*ids, "|", *[x.decode() for x in still_indexed]]

    assert asyncio.run(scenario()) == ["new", "|", "new"]
