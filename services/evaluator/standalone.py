"""``python -m services.evaluator.standalone``: standalone evaluation workers, no HTTP
(``IFR_EVALUATOR_WORKERS`` more consumers of the queue's group, at least one), for another machine or
container (compose's ``evaluator-worker``). It reads the evaluator's settings (``IFR_EVALUATOR_*`` /
``IFR_*``) and needs Redis and env, not the evaluator service."""

from __future__ import annotations

import asyncio

from services.common.auth import issue_token
from services.common.clients.env import AsyncEnvClient
from services.common.logs import configure_logging
from services.common.redis_client import open_redis
from services.evaluator import runtime
from services.evaluator.config import EvaluatorSettings


async def main() -> None:
    settings = EvaluatorSettings()  # type: ignore[call-arg]  # values come from the environment
    configure_logging("evaluator", settings.log_level, settings.log_file)
    redis = open_redis(settings.redis_url.get_secret_value())
    token = issue_token(settings.auth_secret.get_secret_value(), "evaluator", ["evaluator"])
    env = AsyncEnvClient(settings.env_url, token, timeout=120.0)
    try:
        await runtime.rename_untagged(redis)
        ctx = runtime.context(settings, redis, env)
        workers = [runtime.worker(settings, ctx, redis) for _ in range(max(1, settings.workers))]
        await asyncio.gather(*(w.serve() for w in workers))
    finally:
        await env.aclose()
        await redis.aclose()


if __name__ == "__main__":
    asyncio.run(main())
