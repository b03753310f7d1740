"""The base of the typed HTTP clients (env, model, orchestrator): bearer token, request ids, the
codec on both directions, and the JSON error shape turned back into ``ApiError``."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any, Generic, Self, TypeVar
from urllib.parse import quote

import httpx
from pydantic import BaseModel

from services.common.codec import BINARY_MEDIA_TYPE, pack, unpack
from services.common.errors import ApiError

R = TypeVar("R", bound=BaseModel)

# uvicorn closes a connection that has been idle for SERVER_KEEP_ALIVE_S. A client that reuses it in
# that instant loses the request (RemoteProtocolError or ReadError). In CI the model's readiness probe of
# env was lost so, and the orchestrator's /readyz answered 503 with every service up. The services'
# clients therefore drop an idle connection well before a server would, and open a new one instead.
SERVER_KEEP_ALIVE_S = 5  # whole seconds: uvicorn's setting is an int
CLIENT_KEEP_ALIVE_S = 1.0
POOL_LIMITS = httpx.Limits(keepalive_expiry=CLIENT_KEEP_ALIVE_S)


@dataclass
class Call(Generic[R]):
    """One endpoint call, described once and sent by either client (so the sync and asyncio twins
    of a typed client cannot drift apart): method, path, body model, the model of the answer."""

    method: str
    path: str
    result: type[R] | None
    body: BaseModel | None = None
    params: dict[str, Any] = field(default_factory=dict)
    arrays: bool = False  # body or answer holds arrays: worth the binary encoding

    def kwargs(self, binary: bool) -> dict[str, Any]:
        use_binary = binary and self.arrays
        body = None
        if self.body is not None:
            body = self.body.model_dump(mode="python" if use_binary else "json", exclude_none=True)
        return dict(body=body, params=self.params or None, binary=use_binary, binary_body=use_binary)

    def parse(self, document: Any) -> Any:
        return None if self.result is None else self.result.model_validate(document)


def segment(value: str) -> str:
    """``value`` as one URL path segment: a slash, a dot-dot, a '?' or a control character in an id
    stays inside the segment instead of changing which route (or query) the call reaches."""
    if value in {"", ".", ".."}:
        raise ValueError(f"{value!r} cannot be a path segment")
    return quote(value, safe="")


def _headers(token: str | None, binary: bool) -> dict[str, str]:
    headers = {"accept": BINARY_MEDIA_TYPE if binary else "application/json"}
    if token:
        headers["authorization"] = f"Bearer {token}"
    return headers


def _encode(body: dict[str, Any] | None, binary_body: bool) -> tuple[bytes | None, dict[str, str]]:
    if body is None:
        return None, {}
    if binary_body:
        return pack(body), {"content-type": BINARY_MEDIA_TYPE}
    return json.dumps(body, allow_nan=False).encode(), {"content-type": "application/json"}


def decode_response(response: httpx.Response) -> Any:
    if response.status_code >= 400:
        raise _as_error(response)
    if response.status_code == 204 or not response.content:
        return None
    if response.headers.get("content-type", "").startswith(BINARY_MEDIA_TYPE):
        return unpack(response.content)
    return response.json()


def _as_error(response: httpx.Response) -> ApiError:
    try:
        err = response.json()["error"]
        return ApiError(response.status_code, err["code"], err["message"])
    except (ValueError, KeyError, TypeError):
        return ApiError(response.status_code, "http_error", response.text[:200] or response.reason_phrase)


def retry_after_s(response: httpx.Response) -> float | None:
    """The seconds a 429's ``Retry-After`` asks for (delta-seconds form), else None."""
    if response.status_code != 429:
        return None
    try:
        return max(0.0, float(response.headers.get("retry-after", "")))
    except ValueError:
        return None


class ServiceClient:
    """Synchronous client; ``binary=True`` asks for (and sends) the binary encoding."""

    binary = True  # typed clients send and ask for arrays in the binary encoding unless told otherwise

    def __init__(
        self, base_url: str, token: str | None = None, *, timeout: float = 30.0,
        transport: httpx.BaseTransport | None = None, wait_on_429_s: float = 0.0,
    ) -> None:
        """``wait_on_429_s``: a 429 with ``Retry-After`` is waited out and the call repeated, up to this many
        seconds of waiting per call (0: the 429 is raised at once, for callers that must not stall)."""
        self.base_url = base_url.rstrip("/")
        self.token = token
        self.wait_on_429_s = wait_on_429_s
        self._http = httpx.Client(base_url=self.base_url, timeout=timeout, limits=POOL_LIMITS, transport=transport)

    def request(
        self, method: str, path: str, *, body: dict[str, Any] | None = None,
        params: dict[str, Any] | None = None, binary: bool = False, binary_body: bool = False,
    ) -> Any:
        content, extra = _encode(body, binary_body)
        waited = 0.0
        while True:
            response = self._http.request(
                method, path, content=content, params=params, headers={**_headers(self.token, binary), **extra}
            )
            pause = retry_after_s(response)
            if pause is None or waited + pause > self.wait_on_429_s:
                return decode_response(response)
            time.sleep(pause)
            waited += pause

    def call(self, call: Call[Any]) -> Any:
        return call.parse(self.request(call.method, call.path, **call.kwargs(self.binary)))

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


class AsyncServiceClient:
    """The asyncio twin of ``ServiceClient``, for services calling services."""

    binary = True

    def __init__(
        self, base_url: str, token: str | None = None, *, timeout: float = 30.0,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.token = token
        self._http = httpx.AsyncClient(base_url=self.base_url, timeout=timeout, limits=POOL_LIMITS, transport=transport)

    async def request(
        self, method: str, path: str, *, body: dict[str, Any] | None = None,
        params: dict[str, Any] | None = None, binary: bool = False, binary_body: bool = False,
    ) -> Any:
        content, extra = _encode(body, binary_body)
        response = await self._http.request(
            method, path, content=content, params=params, headers={**_headers(self.token, binary), **extra}
        )
        return decode_response(response)

    async def call(self, call: Call[Any]) -> Any:
        return call.parse(await self.request(call.method, call.path, **call.kwargs(self.binary)))

    async def ready_problem(self) -> str | None:
        """None if the service's /readyz is 200, else why not (for the caller's own /readyz)."""
        try:
            response = await self._http.get("/readyz", timeout=2.0)
        except httpx.HTTPError as exc:
            return f"{self.base_url} unreachable: {exc.__class__.__name__}"
        if response.status_code == 200:
            return None
        return f"{self.base_url} not ready: {_as_error(response).message}"

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(self, *_: object) -> None:
        await self.aclose()
