"""The evaluator's side of the policy-server protocol over a websocket (``ws://`` policy URLs; the server
side is ``services/common/policy_server.py``, the frames docs/protocols.md). Same outcomes as
``PolicyClient`` over HTTP, so the rest of the evaluation cannot tell them apart:

- a valid answer: used;
- a malformed one (not msgpack-numpy, a text frame, not a map, an error frame, failing the schema, over
  the size limit): ``Malformed`` with the reason; a failed step;
- no complete answer within the per-call timeout: ``PolicyTimeout``;
- no connection, a handshake refused or redirected, no metadata frame, or a connection the server closed:
  ``PolicyUnreachable`` (``policy_error``). A call after a closed connection connects again.

Every way an answer can be wrong is the policy's; nothing else leaves this module. The connection goes
to the checked address (never re-resolved) with the name in its Host header, follows no redirect and
uses no proxy from the environment.
"""

from __future__ import annotations

import asyncio
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidURI, PayloadTooBig

from services.common.msgpack_numpy import FrameError, packb, plain, unpackb
from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyObservation, PolicyPrediction
from services.evaluator.addresses import Target
from services.evaluator.policy_client import MAX_ANSWER_BYTES, Malformed, PolicyTimeout, PolicyUnreachable
from services.evaluator.policy_client import validation_reason as _validation_reason

M = TypeVar("M", bound=BaseModel)
_TOO_BIG = 1009  # RFC 6455: the message was too big to process


class _NoRedirects(connect):
    def process_redirect(self, exc: Exception) -> Exception | str:
        return exc  # the handshake's 3xx is refused as it is: a redirect is never followed


class SocketPolicyClient:
    def __init__(self, target: Target, call_timeout_s: float) -> None:
        self.target = target
        self.call_timeout_s = call_timeout_s
        self.metadata: dict[str, Any] | None = None
        self._ws: ClientConnection | None = None

    async def act(self, observation: PolicyObservation, deadline_s: float | None = None) -> PolicyAction | Malformed:
        return await self._call("act", observation, PolicyAction, deadline_s)

    async def predict(self, end: EpisodeEnd, deadline_s: float | None = None) -> PolicyPrediction | Malformed:
        return await self._call("predict", end, PolicyPrediction, deadline_s)

    async def open(self) -> dict[str, Any]:
        """Connect (if not connected): the server's metadata frame (the handshake)."""
        if self._ws is None:
            self._ws = await self._connect()
        return self.metadata or {}

    async def _connect(self) -> ClientConnection:
        try:
            ws = await _NoRedirects(
                self.target.socket_uri,
                host=self.target.address,
                port=self.target.port,
                proxy=None,
                compression=None,
                max_size=MAX_ANSWER_BYTES,
                open_timeout=self.call_timeout_s,
            )
        except (OSError, InvalidHandshake, InvalidURI, TimeoutError) as exc:
            raise PolicyUnreachable(f"policy websocket unreachable at {self.target.url}: {exc}"[:300]) from None
        try:
            first = plain(unpackb(await asyncio.wait_for(ws.recv(), self.call_timeout_s)))  # type: ignore[arg-type]
        except (ConnectionClosed, TimeoutError, FrameError, TypeError, RecursionError) as exc:
            await ws.close()
            raise PolicyUnreachable(f"policy websocket sent no metadata frame on connect: {exc}"[:300]) from None
        if not isinstance(first, dict):
            await ws.close()
            raise PolicyUnreachable("policy websocket's first frame is not a metadata map")
        self.metadata = first
        return ws

    async def _call(self, kind: str, body: BaseModel, answer: type[M], deadline_s: float | None) -> M | Malformed:
        limit = self.call_timeout_s if deadline_s is None else max(0.001, min(self.call_timeout_s, deadline_s))
        frame = packb({"type": kind, **body.model_dump(mode="python", exclude_none=True)})
        try:
            # wait_for bounds the whole call, connecting included: a server that stalls cannot outlast it
            raw = await asyncio.wait_for(self._exchange(frame), limit)
        except TimeoutError:
            raise PolicyTimeout(f"no answer from the policy websocket's {kind} within {limit:g} s") from None
        except ConnectionClosed as exc:
            self._ws = None
            if isinstance(exc.__cause__, PayloadTooBig) or (exc.rcvd is not None and exc.rcvd.code == _TOO_BIG):
                return Malformed(f"{kind}: answer larger than {MAX_ANSWER_BYTES} bytes")
            raise PolicyUnreachable(f"policy websocket closed during {kind}: {exc}"[:300]) from None
        if isinstance(raw, str):
            return Malformed(f"{kind}: answered a text frame; the protocol's frames are binary msgpack")
        try:
            document = plain(unpackb(raw))
        except FrameError as exc:
            return Malformed(f"{kind}: answer is not msgpack-numpy ({exc})"[:300])
        except RecursionError:
            return Malformed(f"{kind}: answer is nested too deeply")
        if not isinstance(document, dict):
            return Malformed(f"{kind}: answer is not a map")
        if "error" in document:
            return Malformed(f"{kind}: the policy answered an error: {str(document['error'])[:200]}")
        document.pop("server_timing", None)
        try:
            return answer.model_validate(document)
        except ValidationError as exc:
            return Malformed(f"{kind}: {_validation_reason(exc)}")

    async def _exchange(self, frame: bytes) -> bytes | str:
        if self._ws is None:
            self._ws = await self._connect()
        await self._ws.send(frame)
        return await self._ws.recv()

    async def aclose(self) -> None:
        if self._ws is not None:
            await self._ws.close()
            self._ws = None
