"""The evaluator's side of the policy-server protocol (services/common/schemas/policy.py).

Outcomes of a call, and what the evaluation does with them:
- a valid answer: used;
- a malformed one (not JSON, failing the schema, a non-2xx status, a redirect, over the size limit, a
  body its own Content-Encoding cannot decode): ``Malformed`` with the reason; a failed step;
- no complete answer within the per-call timeout: ``PolicyTimeout`` (the submission fails: ``timeout``);
- no connection, or one the server broke off mid-answer: ``PolicyUnreachable`` (``policy_error``).

Whatever the server answers, nothing else leaves this module: every way an answer can be wrong is the
policy's doing, and an exception escaping here would be taken for the system's (``infra_error``, which
gives the quota slot back after the policy has seen hidden scenes).

Requests go to the address checked by ``AllowedAddresses`` (never re-resolved), without following
redirects and without any proxy from the environment.
"""

from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import httpx
from pydantic import BaseModel, ValidationError

from services.common.codec import BINARY_MEDIA_TYPE, pack
from services.common.http_client import POOL_LIMITS
from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyInfo, PolicyObservation, PolicyPrediction
from services.evaluator.addresses import Target

M = TypeVar("M", bound=BaseModel)
MAX_ANSWER_BYTES = 4 * 1024 * 1024


class PolicyTimeout(Exception):
    pass


class PolicyUnreachable(Exception):
    pass


@dataclass(frozen=True)
class Malformed:
    reason: str


def validation_reason(exc: ValidationError) -> str:
    first = exc.errors(include_url=False)[0]
    where = ".".join(str(p) for p in first.get("loc", ())) or "answer"
    return f"answer does not match the protocol: {where}: {first.get('msg', '')}"[:300]


class PolicyCalls(Protocol):
    """What an evaluation asks of a policy server, over HTTP (``PolicyClient``) or a websocket
    (``services.evaluator.policy_socket.SocketPolicyClient``)."""

    async def act(
        self, observation: PolicyObservation, deadline_s: float | None = None
    ) -> PolicyAction | Malformed: ...

    async def predict(self, end: EpisodeEnd, deadline_s: float | None = None) -> PolicyPrediction | Malformed: ...

    async def aclose(self) -> None: ...


def policy_client(target: Target, call_timeout_s: float, encoding: str = "json") -> PolicyCalls:
    """The client of ``target``'s protocol: a websocket for ``ws://`` URLs (msgpack-numpy frames, whatever
    ``encoding`` says), HTTP otherwise."""
    if target.scheme == "ws":
        from services.evaluator.policy_socket import SocketPolicyClient

        return SocketPolicyClient(target, call_timeout_s)
    return PolicyClient(target, call_timeout_s, encoding)


async def handshake(target: Target, timeout_s: float) -> dict[str, Any]:
    """Before a submission is accepted (and its quota charged): the policy server's metadata, or
    PolicyUnreachable / PolicyTimeout saying why there is none. Over HTTP its ``GET /healthz`` must
    answer 2xx and ``GET /v1/info`` a ``PolicyInfo``; over a websocket it must send its metadata frame."""
    if target.scheme == "ws":
        from services.evaluator.policy_socket import SocketPolicyClient

        socket = SocketPolicyClient(target, timeout_s)
        try:
            return await asyncio.wait_for(socket.open(), timeout_s)
        except TimeoutError:
            raise PolicyTimeout(f"the policy websocket sent no metadata within {timeout_s:g} s") from None
        finally:
            await socket.aclose()
    client = PolicyClient(target, timeout_s)
    try:
        return await asyncio.wait_for(client.info(), timeout_s)
    except TimeoutError:
        raise PolicyTimeout(
            f"the policy server's /healthz and /v1/info did not answer within {timeout_s:g} s"
        ) from None
    finally:
        await client.aclose()


class PolicyClient:
    def __init__(self, target: Target, call_timeout_s: float, encoding: str = "json") -> None:
        self.target = target
        self.call_timeout_s = call_timeout_s
        self.encoding = encoding
        self._http = httpx.AsyncClient(
            base_url=target.base_url,
            timeout=call_timeout_s,
            limits=POOL_LIMITS,  # a connection the policy server is closing is not reused
            follow_redirects=False,
            trust_env=False,  # no HTTP(S)_PROXY: the request goes to the checked address, nowhere else
            headers={"host": target.host_header},
        )

    async def act(self, observation: PolicyObservation, deadline_s: float | None = None) -> PolicyAction | Malformed:
        return await self._call("/v1/act", observation, PolicyAction, deadline_s)

    async def predict(self, end: EpisodeEnd, deadline_s: float | None = None) -> PolicyPrediction | Malformed:
        return await self._call("/v1/predict", end, PolicyPrediction, deadline_s)

    async def _call(self, path: str, body: BaseModel, answer: type[M], deadline_s: float | None) -> M | Malformed:
        if self.encoding == "binary":
            content, media = pack(body.model_dump(mode="python", exclude_none=True)), BINARY_MEDIA_TYPE
        else:
            content, media = body.model_dump_json(exclude_none=True).encode(), "application/json"
        limit = self.call_timeout_s if deadline_s is None else max(0.001, min(self.call_timeout_s, deadline_s))
        try:
            # wait_for bounds the whole call: a server that trickles bytes cannot outlast the timeout
            status, raw = await asyncio.wait_for(self._send(path, content, media), limit)
        except (TimeoutError, httpx.TimeoutException):
            raise PolicyTimeout(f"no answer from the policy server's {path} within {limit:g} s") from None
        except (httpx.ConnectError, httpx.UnsupportedProtocol) as exc:
            raise PolicyUnreachable(f"policy server unreachable at {path}: {exc.__class__.__name__}") from None
        except httpx.TransportError as exc:
            raise PolicyUnreachable(f"policy server broke off its answer at {path}: {exc.__class__.__name__}") from None
        except httpx.HTTPError as exc:  # DecodingError: a body its Content-Encoding does not decode
            return Malformed(f"{path}: answer could not be decoded ({exc.__class__.__name__})")
        if raw is None:
            return Malformed(f"{path}: answer larger than {MAX_ANSWER_BYTES} bytes")
        if 300 <= status < 400:
            return Malformed(f"{path}: answered a redirect ({status}); redirects are not followed")
        if status >= 300 or status < 200:
            return Malformed(f"{path}: answered HTTP {status}")
        try:
            return answer.model_validate(json.loads(raw))
        except (ValueError, RecursionError) as exc:
            if isinstance(exc, ValidationError):
                return Malformed(f"{path}: {validation_reason(exc)}")
            return Malformed(f"{path}: answer is not JSON")

    async def info(self) -> dict[str, Any]:
        """``GET /healthz`` (2xx) and ``GET /v1/info`` (a ``PolicyInfo``): the handshake's metadata."""
        for path in ("/healthz", "/v1/info"):
            try:
                response = await self._http.get(path, headers={"accept": "application/json"})
            except httpx.HTTPError as exc:
                raise PolicyUnreachable(f"policy server unreachable at {path}: {exc.__class__.__name__}") from None
            if not 200 <= response.status_code < 300:
                raise PolicyUnreachable(f"policy server answered {path} with HTTP {response.status_code}")
        try:
            return PolicyInfo.model_validate(response.json()).model_dump()
        except (ValueError, ValidationError) as exc:
            raise PolicyUnreachable(f"policy server's /v1/info is not the protocol's: {exc}"[:300]) from None

    async def _send(self, path: str, content: bytes, media: str) -> tuple[int, bytes | None]:
        async with self._http.stream(
            "POST", path, content=content, headers={"content-type": media, "accept": "application/json"}
        ) as response:
            chunks, size = [], 0
            async for chunk in response.aiter_bytes():
                size += len(chunk)
                if size > MAX_ANSWER_BYTES:
                    return response.status_code, None
                chunks.append(chunk)
            return response.status_code, b"".join(chunks)

    async def aclose(self) -> None:
        await self._http.aclose()
