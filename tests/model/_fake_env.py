"""A stand-in env service for model-service tests: serves fixed scenes by id the way the real one
does (``GET /v1/scenes/{id}``, binary SceneView; ``/readyz``), in a uvicorn thread on a free port."""

from __future__ import annotations

import threading
import time

import numpy as np
import uvicorn
from fastapi import FastAPI, Request, Response

from services.common.errors import error_response
from services.common.negotiation import respond
from services.common.schemas.scenes import SceneView
from services.stack.redis_server import free_port


class FakeEnv:
    def __init__(self, scenes: dict[str, dict[str, np.ndarray]]) -> None:
        self.scenes = scenes
        self.requests = 0
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        app = FastAPI()

        @app.get("/readyz")
        async def readyz() -> dict[str, str]:
            return {"status": "ready"}

        @app.get("/v1/scenes/{scene_id}")
        async def scene(scene_id: str, request: Request) -> Response:
            self.requests += 1
            if scene_id not in self.scenes:
                return error_response(404, "scene_not_found", f"no scene {scene_id!r}")
            s = self.scenes[scene_id]
            n = s["points"].shape[0]
            view = SceneView(
                scene_id=scene_id, room_type="kitchen", split="train", num_objects=n, object_ids=list(range(n)), **s
            )
            return respond(request, view)

        self.server = uvicorn.Server(uvicorn.Config(app, port=self.port, log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> FakeEnv:
        self.thread.start()
        deadline = time.monotonic() + 10
        while not self.server.started and time.monotonic() < deadline:
            time.sleep(0.02)
        return self

    def __exit__(self, *_: object) -> None:
        self.server.should_exit = True
        self.thread.join(5)
