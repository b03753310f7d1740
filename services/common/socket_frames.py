"""The server side of the websocket protocols (docs/protocols.md): after the metadata frame, every binary
msgpack-numpy frame is one request and gets one answer, in order, with ``server_timing``; a bad request
gets an error frame (``{"error": {status, code, message, details}}``) and the connection stays open.
Used by the model service's robot sessions and by every policy server."""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable
from typing import Any

from pydantic import ValidationError
from starlette.websockets import WebSocket, WebSocketDisconnect

from services.common.errors import REDIS_OUTAGES, ApiError
from services.common.msgpack_numpy import FrameError, packb, plain, unpackb

Handler = Callable[[dict[str, Any]], Awaitable[dict[str, Any]]]
POLICY_VIOLATION = 1008  # RFC 6455's close code for "refused by policy": the token


def error_frame(status: int, code: str, message: str, details: list[Any] | None = None) -> dict[str, Any]:
    return {"error": {"status": status, "code": code, "message": message, "details": details or []}}


def api_error_frame(exc: ApiError) -> dict[str, Any]:
    frame = error_frame(exc.status, exc.code, exc.message, [d.model_dump() for d in exc.details])
    retry = getattr(exc, "retry_after_s", None)
    if retry is not None:
        frame["error"]["retry_after_s"] = float(retry)
    return frame


def validation_error_frame(exc: ValidationError) -> dict[str, Any]:
    details = [
        {"field": ".".join(str(p) for p in e.get("loc", ())) or "request", "message": e.get("msg", "")}
        for e in exc.errors(include_url=False)
    ]
    first = details[0]
    return error_frame(422, "validation_error", f"{first['field']}: {first['message']}", details)


async def _answer(handle: Handler, data: bytes | None) -> dict[str, Any]:
    if data is None:
        return error_frame(415, "unsupported_frame", "send binary msgpack-numpy frames, not text")
    try:
        document = plain(unpackb(data))
        if not isinstance(document, dict):
            return error_frame(422, "validation_error", "a request frame must be a map")
        return await handle(document)
    except FrameError as exc:
        return error_frame(422, "invalid_frame", str(exc))
    except RecursionError:
        return error_frame(422, "invalid_frame", "frame is nested too deeply")
    except ValidationError as exc:
        return validation_error_frame(exc)
    except ApiError as exc:
        return api_error_frame(exc)
    except REDIS_OUTAGES:
        return error_frame(503, "redis_unavailable", "the service's Redis does not answer; retry later")


async def answer_frames(websocket: WebSocket, handle: Handler) -> None:
    """Answer the connection's frames with ``handle`` until the client goes away."""
    prev_total_ms: float | None = None
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            started = time.perf_counter()
            frame = await _answer(handle, message.get("bytes"))
            frame["server_timing"] = {"infer_ms": (time.perf_counter() - started) * 1e3, "prev_total_ms": prev_total_ms}
            await websocket.send_bytes(packb(frame))
            prev_total_ms = (time.perf_counter() - started) * 1e3
            if frame.get("error", {}).get("status") == 401:  # the token went bad mid-connection: told, then closed
                await websocket.close(code=POLICY_VIOLATION, reason=str(frame["error"]["code"]))
                return
    except WebSocketDisconnect:
        return
