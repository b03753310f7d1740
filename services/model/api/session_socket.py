"""Robot sessions over a websocket (``/v1/sessions/ws``): the REST session routes' behaviour in openpi's
shape, for robot stacks that speak websocket + msgpack-numpy (docs/protocols.md).

A connection is one session. On connect the server sends its metadata (what a client needs: the
protocol, the frame encoding, the models it serves, the clouds it takes); then each binary frame the
client sends is one request and gets one answer, in order:
- the first: ``SessionCreate``'s fields (a new session; its state answers, as ``POST /v1/sessions``),
  or ``{"session_id": ...}`` to carry on with a session made earlier (after a reconnect, or over REST);
- then each: ``Observation``'s fields (as ``POST /v1/sessions/{id}/observations``).
Every answer is the ``SessionState`` or ``{"error": {status, code, message, details}}``, both with
``server_timing`` (``infer_ms``: this request inside the server; ``prev_total_ms``: the previous one,
receive to send). A request error leaves the connection open; a token that is missing, invalid,
revoked or expired (checked on connect and before every request) closes it (1008) after its error frame.

Inference never runs on the event loop (the encoder and the nets have their own workers), so one
replica serves many connections at once; a participant's token meets the same per-token limits as over
REST, per request (each frame takes one unit of the rate and holds one of the in-flight slots).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, WebSocket

from services.common.auth import Principal, authorise, parse_bearer, still_valid
from services.common.errors import REDIS_OUTAGES, ApiError
from services.common.msgpack_numpy import packb
from services.common.schemas.models import Observation, SessionCreate, SessionState
from services.common.socket_frames import POLICY_VIOLATION, answer_frames, api_error_frame, error_frame
from services.model.api.limits import held
from services.model.api.sessions import start_session

router = APIRouter()
PROTOCOL = "ifr-session-websocket"
PROTOCOL_VERSION = "1.0"


def metadata(websocket: WebSocket) -> dict[str, Any]:
    state = websocket.app.state
    serving = getattr(state, "serving", None)
    current = getattr(serving, "current", None)
    return {
        "protocol": PROTOCOL,
        "protocol_version": PROTOCOL_VERSION,
        "encoding": "msgpack-numpy (openpi's form: arrays as {__ndarray__, data, dtype, shape})",
        "service": "model",
        "ready": current is not None,
        "model_version": current.version if current is not None else None,
        "trained": bool(current.trained) if current is not None else None,
        "routes": {room: m.version for room, m in (serving.routes if serving is not None else {}).items()},
        "n_points": int(current.config.n_points) if current is not None else None,
        "max_objects": int(state.settings.max_objects),
        "requests": {
            "first": "SessionCreate's fields, or {session_id} to carry on with an existing session",
            "then": "Observation's fields: {object_id, changed}",
        },
        "answers": "SessionState, or {error: {status, code, message, details}}; both with server_timing",
    }


async def _answer(
    websocket: WebSocket, principal: Principal, document: dict[str, Any], session_id: str | None
) -> SessionState:
    """One request -> the session's state (ApiError / ValidationError for a bad one)."""
    state = websocket.app.state
    if session_id is None:
        if set(document) == {"session_id"}:
            return await state.sessions.get(str(document["session_id"]), principal)
        body = SessionCreate.model_validate(document)
        return await start_session(body, principal, state.serving, state.env_scenes, state.sessions,
                                   state.settings.max_objects)  # fmt: skip
    return await state.sessions.observe(session_id, principal, Observation.model_validate(document))


def _token(header: str | None) -> str | None:
    """``Bearer <token>``, or openpi's client form ``Api-Key <token>`` (its ``api_key`` argument)."""
    if header and header.lower().startswith("api-key "):
        return header[len("api-key ") :].strip() or None
    return parse_bearer(header)


@router.websocket("/v1/sessions/ws")
async def session_socket(websocket: WebSocket) -> None:
    await websocket.accept()
    try:
        principal = await authorise(websocket.app.state, _token(websocket.headers.get("authorization")), "participant")
    except ApiError as exc:
        await websocket.send_bytes(packb(api_error_frame(exc)))
        await websocket.close(code=POLICY_VIOLATION, reason=exc.code)
        return
    except REDIS_OUTAGES:
        await websocket.send_bytes(packb(error_frame(503, "redis_unavailable", "the service's Redis does not answer")))
        await websocket.close(code=1011, reason="redis_unavailable")
        return
    await websocket.send_bytes(packb(metadata(websocket)))
    session_id: str | None = None

    async def handle(document: dict[str, Any]) -> dict[str, Any]:
        nonlocal session_id
        await still_valid(websocket.app.state, principal)  # a token revoked or expired while connected
        async with held(websocket.app.state.inference_limits, principal):  # as over REST, per frame
            state = await _answer(websocket, principal, document, session_id)
        session_id = state.session_id
        return state.model_dump(mode="python")

    await answer_frames(websocket, handle)
