"""Builds the evaluation pieces from the evaluator's settings: for the evaluator service (routes plus
``IFR_EVALUATOR_WORKERS`` in-process workers) and for standalone workers (``standalone.py``)."""

from __future__ import annotations

import socket

from services.common.clients.env import AsyncEnvClient
from services.common.redis_client import RedisClient, rename_untagged_keys_at_start
from services.evaluator.addresses import AllowedAddresses
from services.evaluator.config import EvaluatorSettings
from services.evaluator.context import SubmissionsContext
from services.evaluator.phases import phases_from
from services.evaluator.queue import EvaluationQueue, untagged_key
from services.evaluator.records import SubmissionStore
from services.evaluator.worker import EvaluationSettings, EvaluationWorker, Truths, consumer_name

KEYS_TAGGED = "ifr:evaluator:keys-tagged"  # set once the keys named before the hash tag are renamed


async def rename_untagged(redis: RedisClient) -> None:
    """Submissions, quotas, the leaderboard and the queue written before the hash tag, renamed once
    (a service or a standalone worker, whichever starts first)."""
    await rename_untagged_keys_at_start(redis, KEYS_TAGGED, [("ifr:sub:*", untagged_key)])


def allowed_addresses(settings: EvaluatorSettings) -> AllowedAddresses:
    # this process under its bind address and under the machine's name (a container's own address)
    own = [settings.env_url, settings.model_url, f"http://{settings.host}:{settings.port}"]
    own.append(f"http://{socket.gethostname()}:{settings.port}")
    own += [settings.orch_url, *([settings.url] if settings.url else [])]  # the orchestrator; this one as called
    redis_url = settings.redis_url.get_secret_value()
    own.append("http://" + redis_url.split("@")[-1].split("/")[0])  # host:port only, never the password
    return AllowedAddresses.from_settings(settings.policy_allowed_networks, own)


def context(settings: EvaluatorSettings, redis: RedisClient, env: AsyncEnvClient) -> SubmissionsContext:
    return SubmissionsContext(
        store=SubmissionStore(redis),
        phases=phases_from(settings),
        allowed=allowed_addresses(settings),
        env=env,
        truths=Truths(env),
        client_deadline_s=settings.client_deadline_s,
        call_timeout_s=settings.policy_call_timeout_s,
    )


def worker(settings: EvaluatorSettings, ctx: SubmissionsContext, redis: RedisClient) -> EvaluationWorker:
    queue = EvaluationQueue(redis, consumer_name(), settings.claim_idle_s)
    evaluation = EvaluationSettings(
        call_timeout_s=settings.policy_call_timeout_s,
        submission_timeout_s=settings.policy_submission_timeout_s,
        max_failed_steps=settings.policy_max_failed_steps,
        claim_idle_s=settings.claim_idle_s,
        poll_s=settings.poll_s,
    )
    return EvaluationWorker(ctx.store, queue, ctx.env, ctx.phases, ctx.allowed, evaluation)
