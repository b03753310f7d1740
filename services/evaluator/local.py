"""``ifr evaluate``: the dev phase played on one's own stack with the evaluator's own code (the same
tasks in the same order, the same episode loop, the same scoring), so a policy server can be tested
locally before it is submitted; on the same scenes and model the figures equal a dev submission's."""

from __future__ import annotations

import math

from services.common.clients.env import AsyncEnvClient
from services.common.schemas.submissions import RoomScores
from services.evaluator.addresses import AllowedAddresses
from services.evaluator.phases import PhaseConfig, phase_tasks
from services.evaluator.policy_client import policy_client
from services.evaluator.results import overall, room_scores
from services.evaluator.worker import Truths


async def evaluate_locally(
    policy_url: str,
    env: AsyncEnvClient,
    phase: PhaseConfig,
    *,
    allowed: AllowedAddresses,
    call_timeout_s: float = 10.0,
    encoding: str = "json",
    progress=None,  # noqa: ANN001 - a callable(done, total) or None
) -> tuple[list[RoomScores], dict[str, float], list[str]]:
    """(per room type and budget, the leaderboard's columns, the failed steps' reasons)."""
    target = await allowed.check(policy_url)
    policy = policy_client(target, call_timeout_s, encoding)
    truths = Truths(env)
    results, errors = [], []
    try:
        tasks = await phase_tasks(phase, env)
        for done, task in enumerate(tasks):
            played = await truths.play(task, policy, worker="local", time_left=lambda: math.inf)
            results.append(played.result)
            errors += [f"task {task.task} step {step}: {reason}" for step, reason in played.errors]
            if progress is not None:
                progress(done + 1, len(tasks))
    finally:
        await policy.aclose()
    rooms = room_scores(results)
    return rooms, overall(rooms), errors
