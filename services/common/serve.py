"""Run a service app under uvicorn with the address its settings give (``python -m services.<name>``).
The same entry point serves ``make up``, the tests and the Docker images."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import uvicorn
from fastapi import FastAPI

from services.common.http_client import SERVER_KEEP_ALIVE_S
from services.common.settings import ServiceSettings

S = TypeVar("S", bound=ServiceSettings)


def serve(create_app: Callable[[S], FastAPI], settings: S) -> None:
    app = create_app(settings)
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level.lower(),
        log_config=None,  # uvicorn's own lines go through the service's JSON handler too
        access_log=False,  # the request-id middleware already logs errors; metrics count the rest
        timeout_graceful_shutdown=10,
        timeout_keep_alive=SERVER_KEEP_ALIVE_S,  # longer than the clients keep an idle connection
    )
