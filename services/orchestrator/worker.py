"""Drives explore-train runs inside the orchestrator process, so they outlive API requests and
resume after a restart: a task that takes the lease of PENDING or RUNNING runs in Redis, in the queue's
order (runs.py: RUNNING first, then PENDING by creation time), up to ``concurrency`` runs at once
(``IFR_ORCH_RUN_CONCURRENCY``), and drives each (loop.py); when one ends the next in the queue starts.
The others wait PENDING, and their status says how many runs are ahead of them. A run whose process
died (kill -9) keeps its state in Redis; its lease expires after ``lease_s`` and the next process to
look takes it over from the last completed step.

Errors that a restart of another service or of Redis causes (connection refused, 5xx) retry the
step, which is idempotent; anything else fails the run with the reason. While Redis is away the
worker keeps looking at every poll (the runs wait in Redis), and takes them up once it is back.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
import traceback
import uuid

import httpx
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import TimeoutError as RedisTimeoutError

from services.common.errors import ApiError
from services.common.schemas.runs import ACTIVE_RUN_STATES
from services.common.tasks import cancel_and_wait
from services.orchestrator.loop import ExploreTrainRun, RunDeps, RunStopped

log = logging.getLogger("ifr.orchestrator.runs")
TRANSIENT_RETRIES = 120


def _transient(exc: BaseException) -> bool:
    # Redis away (or loading its AOF after a restart) is an outage, like a service's 5xx: the step waits it out
    if isinstance(exc, httpx.HTTPError | RedisConnectionError | RedisTimeoutError):
        return True
    return isinstance(exc, ApiError) and exc.status >= 500


class RunWorker:
    def __init__(self, deps: RunDeps, *, lease_s: float, poll_s: float, concurrency: int = 1) -> None:
        self.deps = deps
        self.lease_s = lease_s
        self.poll_s = poll_s
        self.concurrency = concurrency
        self.token = uuid.uuid4().hex
        self.wake = asyncio.Event()
        self.driving: dict[str, asyncio.Task[None]] = {}

    async def serve(self) -> None:
        try:
            while True:
                self.wake.clear()  # a wake from here on (a run submitted, or one ended) is not lost
                self._reap()
                try:
                    await self._take_up()
                except Exception as exc:  # noqa: BLE001 - Redis away: the runs wait there; look again at the next poll
                    log.warning("looking for runs failed (%s: %s); retrying", exc.__class__.__name__, exc)
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self.wake.wait(), self.poll_s)
        finally:
            # shutting down: each run stopped for sure and its lease released, so the next process resumes it
            await asyncio.gather(*(cancel_and_wait(t) for t in self.driving.values()))
            self._reap()

    def _reap(self) -> None:
        for run_id, task in list(self.driving.items()):
            if task.done():
                del self.driving[run_id]
                error = None if task.cancelled() else task.exception()
                if error is not None:  # Redis gone as it released the lease: the lease expires
                    log.error("releasing run %s failed", run_id, exc_info=error)

    async def _take_up(self) -> None:
        """Start the first runs of the queue that no process drives, while fewer than ``concurrency`` run here."""
        if len(self.driving) >= self.concurrency:
            return
        for status in await self.deps.store.queue():
            if status.run_id in self.driving:
                continue
            if await self.deps.store.take_lease(status.run_id, self.token, self.lease_s):
                task = asyncio.create_task(self._drive_leased(status.run_id), name=f"run {status.run_id}")
                task.add_done_callback(lambda _: self.wake.set())
                self.driving[status.run_id] = task
                if len(self.driving) >= self.concurrency:
                    return

    async def _drive_leased(self, run_id: str) -> None:
        drive = asyncio.create_task(self.drive(run_id))
        try:
            while not drive.done():
                await asyncio.wait({drive}, timeout=self.lease_s / 3)
                if not drive.done() and not await self.deps.store.take_lease(run_id, self.token, self.lease_s):
                    log.warning("lost the lease of run %s; leaving it to its new holder", run_id)
                    break
        finally:
            # ended already, or the lease is lost, or this process is shutting down: stopped for sure
            # (a lost cancel would leave two holders driving one run)
            error = await cancel_and_wait(drive)
            await self.deps.store.release_lease(run_id, self.token)
        if error is not None:  # drive() records its own failures; this is Redis gone at its last save
            log.error("driving run %s ended with an error; the next poll takes it up again", run_id, exc_info=error)

    async def _pause(self, run_id: str, seconds: float) -> None:
        """Wait before a retry, cut short by a stop request (the retry then stops the run at once)."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            await asyncio.sleep(min(left, self.poll_s))
            with contextlib.suppress(Exception):  # Redis away too: wait the pause out
                if await self.deps.store.stop_requested(run_id):
                    return

    async def drive(self, run_id: str) -> None:
        status = await self.deps.store.get(run_id)
        if status is None or status.status not in ACTIVE_RUN_STATES:
            return
        run = ExploreTrainRun(self.deps, status)
        resumed = status.status == "RUNNING"
        status.status = "RUNNING"
        status.started_at = status.started_at or time.time()
        await run.save()
        await run.log(f"{'resumed' if resumed else 'started'} at {status.phase} of loop {status.loop}")
        failures = 0
        while True:
            try:
                await run.drive()
                status.status, status.message = "SUCCEEDED", None
                break
            except RunStopped:
                status.status, status.message = "STOPPED", "stopped on request"
                break
            except Exception as exc:  # noqa: BLE001 - the run records why it ended
                if _transient(exc) and failures < TRANSIENT_RETRIES:
                    failures += 1
                    await run.log(f"retrying {status.phase}: {exc.__class__.__name__}: {exc}")
                    await self._pause(run_id, min(5.0, 0.5 * failures))
                    continue
                log.exception("run %s failed", run_id)
                status.status, status.message = "FAILED", f"{exc.__class__.__name__}: {exc}"
                await run.log("".join(traceback.format_exception_only(exc)).strip())
                break
        status.finished_at = time.time()
        await run.save()
        await run.log(f"{status.status}")
