"""The evaluation worker: one consumer of the queue's group. It takes a submission (or one abandoned by
a dead worker), plays its remaining tasks through the policy server, commits each task's result as soon
as it is scored, and ends the submission once; only then is the queue entry acknowledged.

Failure categories: the policy's (``timeout``: a call or the whole submission took too long;
``policy_error``: unreachable, no longer at an allowed address, or too many malformed answers) and the
system's (``infra_error``: env down beyond the retries, or a bug here), which gives the quota back.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass

import httpx
import numpy as np

from services.common.clients.env import AsyncEnvClient
from services.common.errors import ApiError
from services.common.schemas.models import InlineScene
from services.common.schemas.submissions import Failure, StepError, Submission, Task
from services.evaluator.addresses import AddressRefused, AllowedAddresses
from services.evaluator.phases import PhaseConfig
from services.evaluator.play import Played, inline_scene, play_task
from services.evaluator.policy_client import PolicyCalls, PolicyTimeout, PolicyUnreachable, policy_client
from services.evaluator.queue import Delivery, EvaluationQueue
from services.evaluator.records import SubmissionStore, TaskResult, is_terminal
from services.evaluator.results import room_scores, step_latency

log = logging.getLogger("ifr.evaluator")
MAX_STEP_ERRORS_KEPT = 50
INFRA_RETRIES = 5


class SubmissionFailed(Exception):
    def __init__(self, category: str, message: str) -> None:
        super().__init__(message)
        self.category = category


class SubmissionCancelled(Exception):
    """Its owner cancelled it while it ran: it ends between two tasks."""


def _infra(exc: BaseException) -> bool:
    return isinstance(exc, httpx.HTTPError) or (isinstance(exc, ApiError) and exc.status >= 500)


@dataclass
class EvaluationSettings:
    call_timeout_s: float
    submission_timeout_s: float
    max_failed_steps: int
    claim_idle_s: float
    poll_s: float


class Truths:
    """Ground truth and agent's view per scene, read once per worker (evaluator token)."""

    def __init__(self, env: AsyncEnvClient, capacity: int = 64) -> None:
        self.env = env
        self.capacity = capacity
        self._truth: dict[str, np.ndarray] = {}
        self._scene: dict[str, InlineScene] = {}

    async def truth(self, scene_id: str) -> np.ndarray:
        if scene_id not in self._truth:
            if len(self._truth) >= self.capacity:
                self._truth.pop(next(iter(self._truth)))
            self._truth[scene_id] = np.asarray((await self.env.ground_truth(scene_id)).adjacency, dtype=bool)
        return self._truth[scene_id]

    async def scene(self, scene_id: str) -> InlineScene:
        if scene_id not in self._scene:
            if len(self._scene) >= 4:  # clouds are large; tasks of one scene come one after another
                self._scene.pop(next(iter(self._scene)))
            self._scene[scene_id] = inline_scene(await self.env.get_scene(scene_id))
        return self._scene[scene_id]

    async def play(self, task: Task, policy: PolicyCalls, *, worker: str, time_left: Callable[[], float]) -> Played:
        """One task through the policy server, scored: what a submission's worker and ``ifr evaluate`` run."""
        truth, scene = await self.truth(task.scene_id), await self.scene(task.scene_id)
        return await play_task(task, policy, self.env, scene, truth, worker=worker, time_left=time_left)


def consumer_name() -> str:
    return f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:6]}"


class EvaluationWorker:
    def __init__(
        self,
        store: SubmissionStore,
        queue: EvaluationQueue,
        env: AsyncEnvClient,
        phases: dict[str, PhaseConfig],
        allowed: AllowedAddresses,
        settings: EvaluationSettings,
    ) -> None:
        self.store = store
        self.queue = queue
        self.env = env
        self.phases = phases
        self.allowed = allowed
        self.settings = settings
        self.truths = Truths(env)
        self._last_error: dict[str, str] = {}  # submission id -> its policy's last refused answer (this process)

    @property
    def name(self) -> str:
        return self.queue.consumer

    async def serve(self) -> None:
        await self.queue.ensure_group()
        log.info("worker %s reads the evaluation queue", self.name)
        while True:
            try:
                delivery = await self.queue.next(self.settings.poll_s)
            except Exception as exc:  # noqa: BLE001 - Redis away: wait, the entries stay in the stream
                log.warning("evaluation queue unavailable (%s: %s); retrying", exc.__class__.__name__, exc)
                await asyncio.sleep(self.settings.poll_s)
                continue
            if delivery is None:
                continue
            try:
                await self.handle(delivery)
            except Exception:  # noqa: BLE001 - Redis away mid-way: the entry stays pending, taken over once idle
                log.warning("handling submission %s failed; it will be resumed", delivery.submission_id, exc_info=True)
                await asyncio.sleep(self.settings.poll_s)

    async def handle(self, delivery: Delivery) -> None:
        submission = await self.store.get(delivery.submission_id)
        if submission is None or is_terminal(submission):
            await self.queue.ack(delivery.entry_id)
            return
        slot = (submission.owner, submission.submission_id)
        if not await self.queue.take_slot(*slot):
            await self.queue.defer(delivery)  # one evaluation per participant at a time
            await asyncio.sleep(self.settings.poll_s)  # not a spin when only its submissions wait
            return
        if delivery.reclaimed:
            log.info("worker %s resumes submission %s", self.name, submission.submission_id)
        try:
            async with self.queue.kept(delivery.entry_id, self.settings.claim_idle_s / 3, slot):
                await self.evaluate(submission)
            await self.queue.ack(delivery.entry_id)
        finally:
            await self.queue.give_back_slot(*slot)

    async def evaluate(self, submission: Submission) -> None:
        submission.status = "running"
        submission.started_at = submission.started_at or time.time()
        if not await self.store.save(submission):
            return
        try:
            await self._play_all(submission)
        except SubmissionFailed as exc:
            kept = submission.step_errors[-1] if submission.step_errors else None  # a resumed one's, at least
            last = self._last_error.get(submission.submission_id) or (
                f"task {kept.task}, step {kept.step}: {kept.reason}" if kept else None
            )
            failure = Failure(category=exc.category, message=str(exc), last_policy_error=last)  # type: ignore[arg-type]
            await self._end(submission, failure)
        except SubmissionCancelled:
            await self._end(submission, None, status="cancelled")
        except asyncio.CancelledError:
            raise  # shutting down: the entry stays pending and another worker resumes it
        except Exception as exc:  # noqa: BLE001 - our side failed: the quota is given back
            log.exception("evaluation of %s failed", submission.submission_id)
            await self._end(submission, Failure(category="infra_error", message=f"{exc.__class__.__name__}: {exc}"))
        finally:
            self._last_error.pop(submission.submission_id, None)

    async def _play_all(self, submission: Submission) -> None:
        tasks = submission.tasks
        done = await self.store.task_results(submission.submission_id)
        try:
            target = await self.allowed.check(submission.policy_url or "")
        except AddressRefused as exc:
            raise SubmissionFailed("policy_error", f"policy_url refused: {exc}") from None
        policy = policy_client(target, self.settings.call_timeout_s, submission.encoding)
        try:
            for task in tasks:
                if task.task in done:
                    continue
                if await self.store.cancel_requested(submission.submission_id):
                    raise SubmissionCancelled
                done[task.task] = await self._play_with_retries(submission, task, policy)
                submission.tasks_done = len(done)
                await self.store.save(submission)
        finally:
            await policy.aclose()
        submission.results = room_scores(done[t.task] for t in tasks)
        submission.step_latency_ms = step_latency(done[t.task] for t in tasks)
        await self._end(submission, None)

    async def _play_with_retries(self, submission: Submission, task: Task, policy: PolicyCalls) -> TaskResult:
        for attempt in range(INFRA_RETRIES + 1):
            started = time.monotonic()
            base = submission.evaluation_s

            def time_left(base: float = base, started: float = started) -> float:
                return self.settings.submission_timeout_s - base - (time.monotonic() - started)

            if time_left() <= 0:
                raise SubmissionFailed(
                    "timeout", f"evaluation took longer than {self.settings.submission_timeout_s:g} s"
                )
            try:
                played = await self.truths.play(task, policy, worker=self.name, time_left=time_left)
            except PolicyTimeout as exc:
                raise SubmissionFailed("timeout", str(exc)) from None
            except PolicyUnreachable as exc:
                raise SubmissionFailed("policy_error", str(exc)) from None
            except Exception as exc:
                if not _infra(exc) or attempt == INFRA_RETRIES:
                    raise
                log.warning("task %d of %s: %s; retrying", task.task, submission.submission_id, exc)
                await asyncio.sleep(min(5.0, 0.5 * 2**attempt))
                submission.evaluation_s = base + time.monotonic() - started
                continue
            submission.evaluation_s = base + time.monotonic() - started
            await self.store.commit_task(submission.submission_id, played.result)
            self._record_errors(submission, task, played.errors)
            return played.result
        raise AssertionError("unreachable")

    def _record_errors(self, submission: Submission, task: Task, errors: list[tuple[int, str]]) -> None:
        for step, reason in errors:
            self._last_error[submission.submission_id] = f"task {task.task}, step {step}: {reason}"
            if len(submission.step_errors) < MAX_STEP_ERRORS_KEPT:
                submission.step_errors.append(StepError(task=task.task, step=step, reason=reason))
        submission.step_errors_total += len(errors)
        if submission.step_errors_total > self.settings.max_failed_steps:
            raise SubmissionFailed(
                "policy_error",
                f"{submission.step_errors_total} malformed answers (more than {self.settings.max_failed_steps}); "
                f"first: {submission.step_errors[0].reason}",
            )

    async def _end(self, submission: Submission, failure: Failure | None, status: str | None = None) -> None:
        submission.status = status or ("failed" if failure else "finished")  # type: ignore[assignment]
        submission.failure = failure
        submission.finished_at = time.time()
        await self.store.save(submission)
        outcome = f"failed ({failure.category}: {failure.message})" if failure else submission.status
        log.info("submission %s %s", submission.submission_id, outcome)
