"""A robot session over the model service's websocket (services/model/api/session_socket.py), in the
shape of openpi's ``WebsocketClientPolicy``: connect (the server's metadata arrives first), then one
request, one answer.

    with SessionSocket("ws://127.0.0.1:8002", token) as socket:
        state = socket.start(scene={"points": ..., "centres": ..., "scales": ...}, budget_fraction=0.2)
        while not state.stop:
            state = socket.observe(state.next_object, changed=robot.act(state.next_object))

Answers are the REST routes' ``SessionState``; an error frame raises ``ApiError`` (the connection stays
usable unless the server closed it); ``last_timing`` holds the server's ``server_timing``.
"""

from __future__ import annotations

from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from services.common.errors import ApiError, ErrorDetail
from services.common.msgpack_numpy import MAX_FRAME_BYTES, packb, plain, unpackb
from services.common.schemas.models import SessionState

PATH = "/v1/sessions/ws"


def socket_url(base_url: str) -> str:
    """``http://host:port`` (or ``ws://``) -> the session socket's ``ws://host:port/v1/sessions/ws``."""
    url = base_url.rstrip("/")
    for plain_scheme, ws_scheme in (("http://", "ws://"), ("https://", "wss://")):
        if url.startswith(plain_scheme):
            url = ws_scheme + url[len(plain_scheme) :]
    return url if url.endswith(PATH) else url + PATH


def raise_for_error(frame: dict[str, Any]) -> dict[str, Any]:
    error = frame.get("error")
    if isinstance(error, dict):
        details = [ErrorDetail(**d) for d in error.get("details", []) if isinstance(d, dict)]
        raise ApiError(int(error.get("status", 500)), str(error.get("code")), str(error.get("message")), details)
    return frame


class SessionSocket:
    def __init__(self, base_url: str, token: str, timeout_s: float = 60.0) -> None:
        self.url = socket_url(base_url)
        self.timeout_s = timeout_s
        self._ws: ClientConnection = connect(
            self.url,
            additional_headers={"Authorization": f"Bearer {token}"},
            max_size=MAX_FRAME_BYTES,
            open_timeout=timeout_s,
            compression=None,  # frames are mostly float arrays: deflate costs more than it saves
            proxy=None,  # the address given, not a proxy from the environment
        ).__enter__()  # the context-manager form (websockets >= 17 warns otherwise); close() ends it
        self.metadata = raise_for_error(self._receive())
        self.last_timing: dict[str, Any] = {}

    def _receive(self) -> dict[str, Any]:
        try:
            frame = plain(unpackb(self._ws.recv(timeout=self.timeout_s)))  # type: ignore[arg-type]
        except ConnectionClosed as exc:
            raise ApiError(503, "connection_closed", f"the session socket closed: {exc}") from None
        if not isinstance(frame, dict):
            raise ApiError(502, "invalid_frame", "the server sent a frame that is not a map")
        return frame

    def request(self, document: dict[str, Any]) -> SessionState:
        try:
            self._ws.send(packb(document))
        except ConnectionClosed as exc:
            raise ApiError(503, "connection_closed", f"the session socket closed: {exc}") from None
        frame = self._receive()
        self.last_timing = frame.pop("server_timing", {}) or {}
        return SessionState.model_validate(raise_for_error(frame))

    def start(self, **create: Any) -> SessionState:
        """A new session: ``SessionCreate``'s fields (``scene`` or ``scene_id``, budget, rule, ...)."""
        return self.request(create)

    def resume(self, session_id: str) -> SessionState:
        return self.request({"session_id": session_id})

    def observe(self, object_id: int, changed: list[int]) -> SessionState:
        return self.request({"object_id": int(object_id), "changed": [int(j) for j in changed]})

    def close(self) -> None:
        self._ws.close()

    def __enter__(self) -> SessionSocket:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
