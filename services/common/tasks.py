"""Stopping asyncio tasks for sure.

On Python 3.11 a cancel can be lost: when it lands in the loop step in which the future an
``asyncio.wait_for`` inside the task awaits completes, ``wait_for`` returns that result and the
``CancelledError`` is gone (CPython gh-86296, fixed in 3.12). redis-py sends every command through a
``wait_for`` when a socket timeout is set (``open_redis`` sets one), so any task that talks to Redis
can lose a cancel now and then; it then runs on, and
``task.cancel(); await task`` waits for it forever. That wedged the evaluation worker on CI (its
claim renewer lived on after its submission ended) and kept the orchestrator from shutting down.
"""

from __future__ import annotations

import asyncio
from typing import Any

RECANCEL_S = 0.5


async def cancel_and_wait(task: asyncio.Task[Any], recancel_s: float = RECANCEL_S) -> BaseException | None:
    """Cancel ``task`` and return once it has ended, cancelling it again every ``recancel_s`` while it
    still runs. Returns the exception it ended with (None if it was cancelled or returned), so the
    caller decides whether to log it; nothing is left unretrieved.

    Unlike ``with suppress(CancelledError): await task``, a cancel of the caller itself propagates
    (``asyncio.wait`` never absorbs it); the task is then left cancelled, not awaited."""
    while not task.done():
        task.cancel()
        await asyncio.wait({task}, timeout=recancel_s)
    return None if task.cancelled() else task.exception()
