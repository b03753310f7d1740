"""Stopping tasks for sure: on Python 3.11 a cancel that lands as an ``asyncio.wait_for`` inside the
task completes is lost (CPython gh-86296); redis-py sends every command through one. A single cancel
then leaves the task running, which wedged the evaluation worker on CI."""

from __future__ import annotations

import asyncio
import sys

from services.common.tasks import cancel_and_wait


def _looping_on_wait_for() -> tuple[asyncio.Task[None], list[asyncio.Future[int]]]:
    """A task that, like a Redis client's loop, awaits one ``wait_for`` after another."""
    loop = asyncio.get_running_loop()
    pending: list[asyncio.Future[int]] = []

    async def body() -> None:
        while True:
            pending.append(loop.create_future())
            await asyncio.wait_for(pending[-1], 10)

    return asyncio.create_task(body()), pending


def test_a_cancel_lost_inside_wait_for_is_repeated_until_the_task_ends() -> None:
    async def scenario() -> tuple[bool, bool, BaseException | None]:
        task, pending = _looping_on_wait_for()
        await asyncio.sleep(0)
        pending[-1].set_result(1)  # the awaited future completes...
        task.cancel()  # ...in the same loop step as the cancel
        await asyncio.wait({task}, timeout=0.3)
        survived_one_cancel = not task.done()
        pending[-1].set_result(2)
        task_result = await asyncio.wait_for(cancel_and_wait(task, recancel_s=0.05), 5)
        return survived_one_cancel, task.cancelled(), task_result

    survived, cancelled, result = asyncio.run(scenario())
    if sys.version_info < (3, 12):
        assert survived  # the premise: one cancel was not enough on this Python
    assert cancelled and result is None


def test_the_error_a_task_ended_with_is_returned_not_raised() -> None:
    async def scenario() -> BaseException | None:
        async def fails() -> None:
            raise RuntimeError("redis went away")

        task = asyncio.create_task(fails())
        await asyncio.sleep(0)
        return await cancel_and_wait(task)

    error = asyncio.run(scenario())
    assert isinstance(error, RuntimeError) and "redis went away" in str(error)


def test_a_cancel_of_the_caller_is_not_absorbed() -> None:
    """``with suppress(CancelledError): await task`` swallowed the caller's own cancel, so a shutdown
    went on waiting; cancel_and_wait lets it through even while the task refuses to end."""

    async def scenario() -> tuple[bool, bool]:
        release = asyncio.Event()

        async def stubborn() -> None:
            while not release.is_set():
                try:
                    await asyncio.sleep(1)
                except asyncio.CancelledError:
                    continue

        task = asyncio.create_task(stubborn())
        waiter = asyncio.create_task(cancel_and_wait(task, recancel_s=0.05))
        await asyncio.sleep(0.2)
        waiter.cancel()
        await asyncio.wait({waiter}, timeout=2)
        caller_ended = waiter.done() and waiter.cancelled()
        release.set()
        await asyncio.wait({task}, timeout=2)
        return caller_ended, task.done()

    caller_ended, task_ended = asyncio.run(scenario())
    assert caller_ended and task_ended
