"""A policy server: the protocol's two routes around any object with ``act`` and ``predict``, and the
same two over a websocket (``/v1/ws``, docs/protocols.md).

``protocol_app(policy)`` is a complete server (request ids, the system's JSON error shape, JSON or
binary bodies; msgpack-numpy frames on the websocket); its OpenAPI document is the REST protocol itself,
which the evaluator service publishes at ``/v1/protocol/openapi.json``. ``run(app, port)`` serves it
with uvicorn.
"""

from __future__ import annotations

import argparse
from typing import Any, Protocol

from fastapi import FastAPI, Request, WebSocket

from services.common.errors import install_error_handlers
from services.common.http_client import SERVER_KEEP_ALIVE_S
from services.common.middleware import RequestContextMiddleware
from services.common.msgpack_numpy import packb
from services.common.negotiation import body_doc, parse_body, register_body_schemas
from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyInfo, PolicyObservation, PolicyPrediction
from services.common.socket_frames import answer_frames, error_frame

PROTOCOL_VERSION = "1.0"
SOCKET_PATH = "/v1/ws"
SOCKET_PROTOCOL = "ifr-policy-websocket"
DESCRIPTION = """What a policy server must answer to be evaluated (remote evaluation, `policy_server` mode).

Before a submission is accepted (and charged to the quota) the evaluator makes a handshake: `GET
/healthz` must answer 2xx and `GET /v1/info` `{name, description}`; a server that does not is refused
with `policy_handshake_failed`. The evaluator then plays each task of the phase as one episode: `POST
/v1/act` with the scene's objects at step 0 (per object a unit point cloud FP32 [2048, 3], a centre and
a scale: `scene`), then after each action the row it revealed (`revealed`: the ids of the objects whose
state changed); the server answers the object to act on next or `stop`. When the budget is spent,
everything is touched or the policy stopped, `POST /v1/predict` asks for the predicted graph as
`[trigger, responder]` pairs.

Bodies are JSON (arrays as `{datatype, shape, data}`), or `application/x-safetensors` when the submission
asked for `encoding: binary`. Each call must be answered within the per-call timeout; a malformed answer
(bad JSON, schema, status, a redirect, an unknown or repeated object) is a failed step: it uses one action
of the budget, reveals nothing, and its reason comes back in the next observation's `last_error`.

The same protocol over a websocket: a submission whose `policy_url` is `ws://host:port/v1/ws` is played
over one connection. On connect the server sends its metadata (`protocol: ifr-policy-websocket`,
`protocol_version`, `name`, `description`); then each msgpack-numpy frame the evaluator sends,
`{type: act, ...observation}` or `{type: predict, ...episode end}`, gets one frame back: the action or the
prediction (with `server_timing`, which the evaluator ignores)."""


class Policy(Protocol):
    name: str
    description: str

    async def act(self, observation: PolicyObservation) -> PolicyAction: ...

    async def predict(self, end: EpisodeEnd) -> PolicyPrediction: ...


def protocol_app(policy: Policy | None = None) -> FastAPI:
    app = FastAPI(
        title="IFR-Explore policy-server protocol",
        version=PROTOCOL_VERSION,
        description=DESCRIPTION,
        docs_url=None,
        redoc_url=None,
    )
    install_error_handlers(app)
    app.add_middleware(RequestContextMiddleware, service="policy")

    def _policy() -> Policy:
        assert policy is not None, "a protocol app without a policy only documents the protocol"
        return policy

    @app.post(
        "/v1/act",
        response_model=PolicyAction,
        summary="The observation -> the object to act on, or stop",
        openapi_extra=body_doc(PolicyObservation),
    )
    async def act(request: Request) -> PolicyAction:
        return await _policy().act(await parse_body(request, PolicyObservation))

    @app.post(
        "/v1/predict",
        response_model=PolicyPrediction,
        summary="The end of the episode -> the predicted relation graph",
        openapi_extra=body_doc(EpisodeEnd),
    )
    async def predict(request: Request) -> PolicyPrediction:
        return await _policy().predict(await parse_body(request, EpisodeEnd))

    @app.get("/v1/info", response_model=PolicyInfo, summary="The handshake: what this policy is")
    async def info() -> PolicyInfo:
        p = _policy()
        return PolicyInfo(name=p.name, description=p.description)

    @app.websocket(SOCKET_PATH)
    async def socket(websocket: WebSocket) -> None:
        p = _policy()
        await websocket.accept()
        meta = {"protocol": SOCKET_PROTOCOL, "protocol_version": PROTOCOL_VERSION, "name": p.name}
        await websocket.send_bytes(packb({**meta, "description": p.description}))

        async def handle(document: dict[str, Any]) -> dict[str, Any]:
            kind = document.pop("type", None)
            if kind == "act":
                return (await p.act(PolicyObservation.model_validate(document))).model_dump(mode="python")
            if kind == "predict":
                return (await p.predict(EpisodeEnd.model_validate(document))).model_dump(mode="python")
            return error_frame(422, "validation_error", "type: must be 'act' or 'predict'")

        await answer_frames(websocket, handle)

    @app.get("/healthz", summary="The handshake: liveness")
    async def healthz() -> dict[str, str]:
        return {"status": "alive"}

    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            spec = build()
            register_body_schemas(spec, [PolicyObservation, EpisodeEnd])
            app.openapi_schema = spec
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app


def protocol_spec() -> dict[str, Any]:
    return protocol_app().openapi()


def arguments(description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=9100)
    return parser


def run(app: FastAPI, host: str, port: int) -> None:
    import uvicorn

    uvicorn.run(
        app, host=host, port=port, log_level="warning", access_log=False, timeout_keep_alive=SERVER_KEEP_ALIVE_S
    )
