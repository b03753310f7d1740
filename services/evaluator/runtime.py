"""Builds the evaluation pieces from the evaluator's settings: for the evaluator service (routes plus
``IFR_EVALUATOR_WORKERS`` in-process workers) and for standalone workers (``standalone.py``)."""

from __future__ import annotations

import socket

from redis.asyncio import Redis

from services.common.clients.env import AsyncEnvClient
from services.evaluator.addresses import AllowedAddresses
from services.evaluator.config import EvaluatorSettings
from services.evaluator.context import SubmissionsContext
from services.evaluator.phases import phases_from
from services.evaluator.queue import EvaluationQueue
from services.evaluator.records import SubmissionStore
from services.evaluator.worker import EvaluationSettings, EvaluationWorker, Truths, consumer_name


def allowed_addresses(settings: EvaluatorSettings) -> AllowedAddresses:
    # this process under its bind address and under the machine's name (a container's own address)
    own = [settings.env_url, settings.model_url, f"http://{settings.host}:{settings.port}"]
    own.append(f"http://{socket.gethostname()}:{settings.port}")
    own += [settings.orch_url, *([settings.url] if settings.url else [])]  # the orchestrator; this one as called
    redis_url = settings.redis_url.get_secret_value()
    own.append("http://" + redis_url.split("@")[-1].split("/")[0])  # host:port only, never the password
    return AllowedAddresses.from_settings(settings.policy_allowed_networks, own)


def context(settings: EvaluatorSettings, redis: Redis, env: AsyncEnvClient) -> SubmissionsContext:
    return SubmissionsContext(
        store=SubmissionStore(redis),
        phases=phases_from(settings),
        allowed=allowed_addresses(settings),
        env=env,
        truths=Truths(env),
        client_deadline_s=settings.client_deadline_s,
    )


def worker(settings: EvaluatorSettings, ctx: SubmissionsContext, redis: Redis) -> EvaluationWorker:
    queue = EvaluationQueue(redis, consumer_name(), settings.claim_idle_s)
    evaluation = EvaluationSettings(
        call_timeout_s=settings.policy_call_timeout_s,
        submission_timeout_s=settings.policy_submission_timeout_s,
        max_failed_steps=settings.policy_max_failed_steps,
        claim_idle_s=settings.claim_idle_s,
        poll_s=settings.poll_s,
    )
    return EvaluationWorker(ctx.store, queue, ctx.env, ctx.phases, ctx.allowed, evaluation)
