"""The in-service side of training jobs: runs PENDING jobs one at a time, each in a worker process
(``python -m services.model.jobs.worker``), and turns the worker's events into the job record.

Never RUNNING forever: a RUNNING job whose runner's heartbeat has expired is an orphan of a crashed
process (its worker died with it: PR_SET_PDEATHSIG) and any replica fails it with that reason; at
shutdown the running worker is killed and its job failed; a worker that exits without a verdict
fails its job with its exit code.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import json
import logging
import os
import signal
import sys
import time
import uuid
from dataclasses import asdict
from typing import Any

from services.common.schemas.models import EpochProgress
from services.common.tasks import cancel_and_wait
from services.model.config import ModelSettings
from services.model.jobs.records import JobRecords
from services.model.jobs.worker import WorkerTask

log = logging.getLogger("ifr.model.jobs")
_PR_SET_PDEATHSIG = 1
ORPHAN_MESSAGE = "the model service running this job stopped or crashed; submit it again to retry"


def _die_with_parent() -> None:
    # runs in the child between fork and exec: the worker must not outlive the service that reads it
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


SPIN_COUNT = "10000000"
"""Spins of an idle OpenMP thread before it sleeps (libgomp counts iterations: about a quarter of a
second here, then the thread gives its core back)."""


def worker_environment(spin_wait: bool) -> dict[str, str]:
    """The service's environment for a training worker. With `spin_wait` its OpenMP threads spin
    between ops for a bounded while instead of sleeping at once: a BR step is hundreds of small
    parallel ops, and waking a sleeping thread for each one made BR epochs 1.8-1.9x slower on 2
    cores (bench/bench_wait_policy.py; the default schedule took 916 s against 698 s, README
    Speed). The service itself keeps PASSIVE: its inference runs on its own single-threaded
    workers. Without `spin_wait`: OMP_WAIT_POLICY as the service has it (PASSIVE unless told
    otherwise)."""
    if spin_wait:
        return {**os.environ, "OMP_WAIT_POLICY": "ACTIVE", "GOMP_SPINCOUNT": SPIN_COUNT}
    return {**os.environ, "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY", "PASSIVE")}


class JobRunner:
    def __init__(self, records: JobRecords, settings: ModelSettings) -> None:
        self.records = records
        self.settings = settings
        self.wake = asyncio.Event()
        self._proc: asyncio.subprocess.Process | None = None
        self._job_id: str | None = None
        self._task: asyncio.Task[None] | None = None
        self._heartbeat: asyncio.Task[None] | None = None
        self.instance = uuid.uuid4().hex

    async def reconcile(self) -> list[str]:
        """Fail the RUNNING jobs whose runner is gone (its heartbeat expired: a crashed or restarted
        replica); returns their ids. Jobs of live replicas are left alone."""
        orphans = []
        for job_id in await self.records.with_status("RUNNING"):
            data = await self.records.raw(job_id) or {}
            owner = data.get("runner", "")
            if owner == self.instance and self._job_id == job_id:
                continue
            if owner and owner != self.instance and await self.records.runner_alive(owner):
                continue
            if await self.records.finish(job_id, "FAILED", ORPHAN_MESSAGE):
                await self.records.append_log(job_id, f"[runner] {ORPHAN_MESSAGE}")
                log.warning("job %s was RUNNING under a runner that is gone: marked FAILED", job_id)
                orphans.append(job_id)
        return orphans

    def start(self) -> None:
        self._task = asyncio.create_task(self._loop(), name="job-runner")
        self._heartbeat = asyncio.create_task(self._beat(), name="job-runner-heartbeat")

    async def _beat(self) -> None:
        while True:
            with contextlib.suppress(Exception):  # Redis down: the next beat retries
                await self.records.heartbeat(self.instance, ttl_s=self.settings.job_heartbeat_ttl_s)
            await asyncio.sleep(self.settings.job_heartbeat_ttl_s / 4)

    async def _loop(self) -> None:
        last_reconcile = -float("inf")
        while True:
            try:
                if time.monotonic() - last_reconcile > self.settings.job_heartbeat_ttl_s / 2:
                    await self.reconcile()
                    last_reconcile = time.monotonic()
                pending = await self.records.with_status("PENDING")
                if pending:
                    await self._run(pending[0])
                    continue
            except asyncio.CancelledError:
                raise
            except Exception:  # Redis down for a moment: keep the runner alive, try again
                log.exception("job runner iteration failed")
            self.wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.wake.wait(), timeout=1.0)

    async def stop_job(self, job_id: str) -> None:
        """Stop from any state: PENDING ends STOPPED now; RUNNING gets SIGTERM (stop after the batch),
        then SIGKILL after the grace period; a finished job is left as it is."""
        await self.records.request_stop(job_id)
        if await self.records.transition(
            job_id, ["PENDING"], "STOPPED", finished_at=repr(time.time()), message="stopped before it started"
        ):
            return
        if self._job_id == job_id and self._proc is not None and self._proc.returncode is None:
            self._proc.send_signal(signal.SIGTERM)
            asyncio.get_running_loop().call_later(self.settings.job_stop_grace_s, self._kill_if, job_id)

    def _kill_if(self, job_id: str) -> None:
        if self._job_id == job_id and self._proc is not None and self._proc.returncode is None:
            self._proc.kill()

    async def shutdown(self) -> None:
        proc, job_id = self._proc, self._job_id  # cancelling the loop clears them
        for task in (self._task, self._heartbeat):
            if task is not None:
                await cancel_and_wait(task)
        if proc is not None and job_id is not None:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
            message = "the model service shut down during the job; submit it again to retry"
            if await self.records.finish(job_id, "FAILED", message):
                await self.records.append_log(job_id, f"[runner] {message}")

    def _task_for(self, job_id: str, data: dict[str, str]) -> WorkerTask:
        s = self.settings
        return WorkerTask(
            job_id=job_id,
            request=json.loads(data["request"]),
            base=data.get("base") or None,
            store=str(s.store),
            redis_url=s.redis_url.get_secret_value(),
            env_url=s.env_url,
            auth_secret=s.auth_secret.get_secret_value(),
            threads=s.job_threads,
        )

    async def _spawn(self) -> asyncio.subprocess.Process:
        return await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "services.model.jobs.worker",
            stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.PIPE,
            preexec_fn=_die_with_parent,
            # its own process group: a signal to the service's group (Ctrl-C, `make down`) reaches
            # the service, whose shutdown then fails the job with the reason
            start_new_session=True,
            env=worker_environment(self.settings.job_spin_wait),
        )

    async def _run(self, job_id: str) -> None:
        data = await self.records.raw(job_id)
        if data is None or not await self.records.transition(
            job_id, ["PENDING"], "RUNNING", started_at=repr(time.time()), runner=self.instance
        ):
            return  # stopped (or taken) between the scan and now
        await self.records.append_log(job_id, "[runner] starting worker process")
        try:
            proc = await self._spawn()
        except OSError as exc:
            await self.records.finish(job_id, "FAILED", f"could not start the worker process: {exc}")
            return
        self._proc, self._job_id = proc, job_id
        verdict: dict[str, Any] | None = None
        try:
            assert proc.stdin is not None
            proc.stdin.write((json.dumps(asdict(self._task_for(job_id, data))) + "\n").encode())
            await proc.stdin.drain()
            proc.stdin.close()
            watcher = asyncio.create_task(self._watch_stop(job_id, proc))
            try:
                verdict, _ = await asyncio.gather(self._events(job_id, proc), self._stderr(job_id, proc))
            finally:
                watcher.cancel()
        except (BrokenPipeError, ConnectionResetError):
            pass  # the worker died at once; its exit code and stderr say why
        finally:
            self._proc, self._job_id = None, None
        await self._conclude(job_id, verdict, await proc.wait())

    async def _watch_stop(self, job_id: str, proc: asyncio.subprocess.Process) -> None:
        # a stop asked of another replica only reaches this one through the record
        while proc.returncode is None:
            await asyncio.sleep(1.0)
            data = await self.records.raw(job_id)
            if data and data.get("stop_requested") == "1" and proc.returncode is None:
                proc.send_signal(signal.SIGTERM)
                await asyncio.sleep(self.settings.job_stop_grace_s)
                if proc.returncode is None:
                    proc.kill()
                return

    async def _events(self, job_id: str, proc: asyncio.subprocess.Process) -> dict[str, Any] | None:
        """Apply the worker's events to the record; returns its verdict (done/stopped/failed)."""
        assert proc.stdout is not None
        verdict = None
        async for raw in proc.stdout:
            try:
                event = json.loads(raw)
            except ValueError:
                await self.records.append_log(job_id, raw.decode(errors="replace").rstrip())
                continue
            kind = event.pop("event", None)
            if kind == "log":
                await self.records.append_log(job_id, str(event.get("line", "")))
            elif kind == "epoch":
                await self.records.record_epoch(job_id, EpochProgress(**event))
            elif kind in {"done", "stopped", "failed"}:
                verdict = {"event": kind, **event}
        return verdict

    async def _stderr(self, job_id: str, proc: asyncio.subprocess.Process) -> None:
        assert proc.stderr is not None
        async for raw in proc.stderr:
            await self.records.append_log(job_id, "[stderr] " + raw.decode(errors="replace").rstrip())

    async def _conclude(self, job_id: str, verdict: dict[str, Any] | None, code: int) -> None:
        data = await self.records.raw(job_id) or {}
        stop_requested = data.get("stop_requested") == "1"
        kind = verdict["event"] if verdict else None
        if kind == "done":
            assert verdict is not None
            replay = {
                "replay_upto": str(verdict.get("replay_upto") or ""),
                "replay_records": str(verdict.get("replay_records", "")),
                "replay_acknowledged": str(verdict.get("acked", "")),
            }
            await self.records.finish(job_id, "SUCCEEDED", result_version=str(verdict["version"]), **replay)
        elif stop_requested:
            await self.records.finish(job_id, "STOPPED", "stopped on request")
        elif kind == "stopped":
            # SIGTERM nobody asked for through /stop: the service (or its host) is going down
            await self.records.finish(job_id, "FAILED", "the worker was terminated before it finished")
        elif kind == "failed":
            await self.records.finish(job_id, "FAILED", str(verdict.get("message", "")))  # type: ignore[union-attr]
        else:
            how = f"was killed by signal {-code}" if code < 0 else f"exited with code {code}"
            await self.records.finish(job_id, "FAILED", f"the worker process {how} without a result; see /logs")
        final = await self.records.get(job_id)
        log.info("job %s ended %s", job_id, final.status if final else "?")
        await self.records.append_log(job_id, f"[runner] job ended {final.status if final else '?'}")
