"""The evaluator app: remote evaluation of submitted policies. It serves the phases, the submissions
(``/v1/phases``, ``/v1/submissions``), the policy-server protocol and the leaderboard (JSON and HTML),
and runs ``IFR_EVALUATOR_WORKERS`` evaluation workers in this process (more run standalone:
``python -m services.evaluator.standalone``).

It calls the env service with a token it mints for itself (subject ``evaluator``, scope ``evaluator``:
it opens episodes on hidden scenes, on a participant's behalf in client mode, and reads the ground
truth to score). Nothing is opened at import time; /readyz stays 503 until Redis and env answer."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import httpx
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from services.common.app import create_service_app
from services.common.auth import issue_token
from services.common.clients.env import AsyncEnvClient
from services.common.errors import RETRY_AFTER_S, error_response
from services.common.tasks import cancel_and_wait
from services.evaluator import runtime
from services.evaluator.api.leaderboard import router as leaderboard_router
from services.evaluator.api.submissions import router as submissions_router
from services.evaluator.config import EvaluatorSettings
from services.evaluator.phases import phases_from

log = logging.getLogger("ifr.evaluator")

VERSION = "0.1.0"
DESCRIPTION = (
    "Remote evaluation of submitted policies (EvalAI's vocabulary): a dev phase on public test-split scenes "
    "and a test phase on hidden scenes, submissions as a policy server the evaluation workers play "
    "(policy_server mode) or played by the participant on the env service (client mode), daily quotas, "
    "and the leaderboard (JSON, and an HTML page at /leaderboard). A participant sees its own submissions "
    "only; the leaderboard is public."
)


async def _env_ready(app: FastAPI) -> str | None:
    env: AsyncEnvClient | None = getattr(app.state, "env", None)
    if env is None:
        return "env client not open yet"
    return await env.ready_problem()


def create_app(settings: EvaluatorSettings | None = None) -> FastAPI:
    settings = settings or EvaluatorSettings()  # type: ignore[call-arg]  # required values come from the env
    phases_from(settings)  # a bad phase setting (or hidden seed) stops the service before it serves

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        token = issue_token(app.state.auth_secret, "evaluator", ["evaluator"])
        app.state.env = AsyncEnvClient(settings.env_url, token, timeout=120.0)
        await runtime.rename_untagged(app.state.redis)
        app.state.submissions = runtime.context(settings, app.state.redis, app.state.env)
        workers = [
            asyncio.create_task(runtime.worker(settings, app.state.submissions, app.state.redis).serve())
            for _ in range(settings.workers)
        ]
        try:
            yield
        finally:
            for task in workers:
                if (error := await cancel_and_wait(task)) is not None:
                    log.error("an evaluation worker had ended with an error", exc_info=error)
            await app.state.env.aclose()

    app = create_service_app(
        service="evaluator",
        version=VERSION,
        settings=settings,
        description=DESCRIPTION,
        routers=[submissions_router, leaderboard_router],
        ready_checks={"env": _env_ready},
        lifespan=lifespan,
    )

    @app.exception_handler(httpx.TransportError)
    async def _dependency_down(_: Request, exc: httpx.TransportError) -> JSONResponse:
        # a route that calls env (a submission's tasks, a client-mode episode) while it is down: the
        # dependency's outage, not a bug
        return error_response(
            503,
            "dependency_unavailable",
            f"a service this one calls does not answer ({exc.__class__.__name__})",
            headers={"Retry-After": str(RETRY_AFTER_S)},
        )

    return app
