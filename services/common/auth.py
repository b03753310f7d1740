"""Access tokens and their scopes, for every service and for remote evaluation later.

A token is ``ifr1.<payload>.<signature>``: base64url JSON claims ``{sub, scp, iat, exp, jti}`` signed
with HMAC-SHA256 under the shared ``IFR_AUTH_SECRET``. Services verify the signature without a
database; every token expires (``DEFAULT_TTL_S``) and one can be revoked early by its id (``jti``),
which services learn from Redis (``RevokedTokens``). The subject owns episodes and sessions.

Scopes, each implying the ones below it:
- ``admin``: model management (promote checkpoints), tokens, everything else;
- ``evaluator``: ground truth (relations, categories, states), replay streams, scoring;
- ``participant``: scenes as an agent may see them, own episodes and sessions.
"""

from __future__ import annotations

import base64
import functools
import hashlib
import hmac
import json
import math
import time
import uuid
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from fastapi import Depends, Request
from redis.exceptions import RedisClusterException, RedisError

from services.common.errors import ApiError

Scope = Literal["participant", "evaluator", "admin"]
_RANK: dict[str, int] = {"participant": 0, "evaluator": 1, "admin": 2}
_PREFIX = "ifr1"


@dataclass(frozen=True)
class TokenLimits:
    """Inference limits an admin wrote into a token (``ifr token issue --inference-per-minute ...``), in
    place of the service's defaults for participants: what training through the gym env needs (many
    steps, one user). Signed with the token, so a holder cannot raise them."""

    per_minute: float
    burst: int
    in_flight: int

    def claim(self) -> dict[str, float | int]:
        return {"pm": self.per_minute, "b": self.burst, "f": self.in_flight}

    @classmethod
    def from_claim(cls, claim: dict[str, Any]) -> TokenLimits:
        limits = cls(float(claim["pm"]), int(claim["b"]), int(claim["f"]))
        if limits.per_minute <= 0 or limits.burst < 1 or limits.in_flight < 1:
            raise ValueError("token limits must be positive")
        return limits


@dataclass(frozen=True)
class Principal:
    subject: str
    scopes: frozenset[str]
    token_id: str
    expires_at: float | None
    limits: TokenLimits | None = None  # None: the service's defaults for its scope

    def has(self, scope: Scope) -> bool:
        return any(_RANK.get(s, -1) >= _RANK[scope] for s in self.scopes)


def _b64(data: bytes) -> str:
    return base64.urlsafe_b64encode(data).rstrip(b"=").decode()


def _unb64(text: str) -> bytes:
    return base64.urlsafe_b64decode(text + "=" * (-len(text) % 4))


def _sign(secret: str, payload: str) -> str:
    return _b64(hmac.new(secret.encode(), payload.encode(), hashlib.sha256).digest())


DEFAULT_TTL_S: dict[str, float] = {"participant": 30 * 86400, "evaluator": 7 * 86400, "admin": 86400}
"""Every token expires: a leaked one is bounded in time; the more it may do, the sooner it goes."""


def default_ttl(scopes: list[str]) -> float:
    return min(DEFAULT_TTL_S[s] for s in scopes if s in DEFAULT_TTL_S)


def token_id(token: str) -> str | None:
    """The ``jti`` claim of a token, read without verifying it (for revoking a token one holds)."""
    try:
        return str(json.loads(_unb64(token.split(".")[1]))["jti"])
    except (IndexError, ValueError, KeyError, TypeError):
        return None


def issue_token(
    secret: str, subject: str, scopes: list[str], ttl_seconds: float | None = None, limits: TokenLimits | None = None
) -> str:
    """A signed token for ``subject``; it expires after ``ttl_seconds`` (default ``DEFAULT_TTL_S`` of
    its most powerful scope); ``limits`` replace the services' per-token inference limits for it."""
    unknown = set(scopes) - set(_RANK)
    if unknown or not scopes:
        raise ValueError(f"scopes must be a non-empty subset of {sorted(_RANK)}, got {scopes}")
    if not subject:
        raise ValueError("subject must not be empty")
    now = time.time()
    ttl = ttl_seconds if ttl_seconds else default_ttl(scopes)
    claims = {
        "sub": subject,
        "scp": sorted(set(scopes)),
        "iat": int(now),
        "exp": int(now + ttl),
        "jti": uuid.uuid4().hex,
    }
    if limits is not None:
        claims["lim"] = TokenLimits.from_claim(limits.claim()).claim()  # checked: positive
    payload = _b64(json.dumps(claims, separators=(",", ":")).encode())
    return f"{_PREFIX}.{payload}.{_sign(secret, payload)}"


def verify_token(secret: str, token: str) -> Principal:
    """The token's principal, or ApiError 401 saying what is wrong with it."""
    principal = _verified(secret, token)
    if principal.expires_at is not None and principal.expires_at < time.time():
        raise ApiError(401, "token_expired", "access token has expired")
    return principal


@functools.lru_cache(maxsize=4096)
def _verified(secret: str, token: str) -> Principal:
    """A token's signature checked and its claims read, once per token: a client sends the same token
    on every request (the expiry is checked on each; a token that fails is never cached)."""
    parts = token.split(".")
    # a token is base64url text: anything else (a non-ASCII byte in a header) is malformed, and
    # must not reach hmac.compare_digest, which refuses non-ASCII str
    if len(parts) != 3 or parts[0] != _PREFIX or not token.isascii():
        raise ApiError(401, "invalid_token", "malformed access token")
    _, payload, signature = parts
    if not hmac.compare_digest(_sign(secret, payload), signature):
        raise ApiError(401, "invalid_token", "access token signature does not verify")
    try:
        claims = json.loads(_unb64(payload))
        return Principal(
            subject=str(claims["sub"]),
            scopes=frozenset(claims["scp"]),
            token_id=str(claims["jti"]),
            expires_at=float(claims["exp"]) if claims.get("exp") else None,
            limits=TokenLimits.from_claim(claims["lim"]) if claims.get("lim") is not None else None,
        )
    except (ValueError, KeyError, TypeError):
        raise ApiError(401, "invalid_token", "access token claims are unreadable") from None


def bearer_token(request: Request) -> str | None:
    return parse_bearer(request.headers.get("authorization"))


def parse_bearer(header: str | None) -> str | None:
    """The token of an ``Authorization`` header's value; None without one, 401 for another scheme."""
    if not header:
        return None
    kind, _, value = header.partition(" ")
    if kind.lower() != "bearer" or not value:
        raise ApiError(401, "invalid_token", "Authorization header must be 'Bearer <token>'")
    return value.strip()


def require(scope: Scope):  # noqa: ANN201 - returns a FastAPI dependency
    """A dependency that yields the caller's Principal if it holds ``scope``: 401 without a valid
    token, 403 with a valid token that lacks the scope. The secret is ``app.state.auth_secret``."""

    async def dependency(request: Request) -> Principal:
        return await authorise(request.app.state, bearer_token(request), scope)

    return dependency


async def still_valid(state: Any, principal: Principal) -> None:
    """ApiError 401 once ``principal``'s token has expired or been revoked: what a long-lived connection
    (a websocket) checks before each request, as every HTTP request checks its token."""
    if principal.expires_at is not None and principal.expires_at < time.time():
        raise ApiError(401, "token_expired", "access token has expired")
    if await REVOKED.contains(state.redis, principal.token_id):
        raise ApiError(401, "token_revoked", "access token has been revoked")


async def authorise(state: Any, token: str | None, scope: Scope) -> Principal:
    """The principal of ``token`` if it holds ``scope`` (ApiError 401 / 403 otherwise); ``state`` is
    the app's (its ``auth_secret`` and ``redis``)."""
    if token is None:
        raise ApiError(401, "missing_token", "this endpoint needs 'Authorization: Bearer <token>'")
    principal = verify_token(state.auth_secret, token)
    if await REVOKED.contains(state.redis, principal.token_id):
        raise ApiError(401, "token_revoked", "access token has been revoked")
    if not principal.has(scope):
        raise ApiError(403, "insufficient_scope", f"this endpoint needs the '{scope}' scope")
    return principal


class RevokedTokens:
    """Token ids revoked before they expire, in the Redis hash ``ifr:auth:revoked`` (jti -> exp).
    Each process re-reads it at most every ``refresh_s`` seconds, so a check costs no Redis call on
    the hot path and a revocation takes effect everywhere within that time."""

    KEY = "ifr:auth:revoked"

    def __init__(self, refresh_s: float = 2.0) -> None:
        self.refresh_s = refresh_s
        self._ids: frozenset[str] = frozenset()
        self._read_at = -math.inf

    async def contains(self, redis: Any, jti: str) -> bool:
        """Whether ``jti`` is revoked. While Redis is down the last list read stands (routes that need
        Redis answer 503 anyway; the ones that do not keep working for tokens valid before)."""
        if time.monotonic() - self._read_at > self.refresh_s:
            try:
                await self._refresh(redis)
            except (RedisError, RedisClusterException):
                self._read_at = time.monotonic()
        return jti in self._ids

    async def _refresh(self, redis: Any) -> None:
        entries = await redis.hgetall(self.KEY)
        now = time.time()
        expired = [k for k, exp in entries.items() if float(exp) < now]
        if expired:
            await redis.hdel(self.KEY, *expired)  # an expired token is refused anyway
        self._ids = frozenset(_text(k) for k in entries if k not in expired)
        self._read_at = time.monotonic()

    @classmethod
    async def revoke(cls, redis: Any, jti: str, expires_at: float | None = None) -> None:
        """Refuse the token ``jti`` from now on (kept until it would have expired: ``expires_at``,
        default the longest default lifetime)."""
        until = expires_at if expires_at is not None else time.time() + max(DEFAULT_TTL_S.values())
        await redis.hset(cls.KEY, jti, str(until))


def _text(value: bytes | str) -> str:
    return value.decode() if isinstance(value, bytes) else value


REVOKED = RevokedTokens()

ParticipantDep = Annotated[Principal, Depends(require("participant"))]
EvaluatorDep = Annotated[Principal, Depends(require("evaluator"))]
AdminDep = Annotated[Principal, Depends(require("admin"))]


def may_access(principal: Principal, owner: str) -> bool:
    """Owners reach their own resources; evaluators and admins reach everyone's."""
    return principal.subject == owner or principal.has("evaluator")
