"""Per-key limits, in process: a token bucket for a rate and a counter for requests in flight.

One participant must not saturate a replica (a 128-object prior costs about 2 s of CPU): the model
service keys both by token subject, the env service keys on-demand scene builds by nothing at all
(one bucket for the process). Limits are per replica; over a limit is 429 with ``Retry-After``.
"""

from __future__ import annotations

import math
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field

from services.common.errors import ApiError


@dataclass
class _Bucket:
    tokens: float
    stamp: float


@dataclass
class RateLimit:
    """``rate`` events per second on average, bursts of up to ``burst``; ``rate <= 0`` allows none."""

    rate: float
    burst: int
    what: str = "requests"
    _buckets: dict[str, _Bucket] = field(default_factory=dict)

    def wait_s(self, key: str) -> float:
        """Take one event for ``key``: 0.0 if allowed, else the seconds until one would be."""
        if self.rate <= 0:
            return math.inf
        now = time.monotonic()
        bucket = self._buckets.get(key)
        if bucket is None:
            bucket = self._buckets[key] = _Bucket(float(self.burst), now)
            if len(self._buckets) > 10_000:  # forget idle keys, full buckets carry no state
                self._forget_full(now)
        bucket.tokens = min(float(self.burst), bucket.tokens + (now - bucket.stamp) * self.rate)
        bucket.stamp = now
        if bucket.tokens >= 1.0:
            bucket.tokens -= 1.0
            return 0.0
        return (1.0 - bucket.tokens) / self.rate

    def take(self, key: str) -> None:
        """Take one event or raise 429 with the wait in ``Retry-After``."""
        wait = self.wait_s(key)
        if wait > 0:
            per_minute = self.rate * 60
            raise TooManyRequests(f"over the limit of {per_minute:g} {self.what} per minute", wait)

    def _forget_full(self, now: float) -> None:
        for key in [k for k, b in self._buckets.items() if b.tokens + (now - b.stamp) * self.rate >= self.burst]:
            del self._buckets[key]


@dataclass
class InFlightLimit:
    """At most ``limit`` requests of one key at a time."""

    limit: int
    _counts: dict[str, int] = field(default_factory=dict)

    @asynccontextmanager
    async def hold(self, key: str) -> AsyncIterator[None]:
        if self._counts.get(key, 0) >= self.limit:
            raise TooManyRequests(f"at most {self.limit} requests at a time per token", 1.0)
        self._counts[key] = self._counts.get(key, 0) + 1
        try:
            yield
        finally:
            self._counts[key] -= 1
            if not self._counts[key]:
                del self._counts[key]


class TooManyRequests(ApiError):
    def __init__(self, message: str, retry_after_s: float) -> None:
        super().__init__(429, "too_many_requests", message)
        self.retry_after_s = retry_after_s

    @property
    def headers(self) -> dict[str, str]:
        wait = self.retry_after_s
        return {"Retry-After": str(max(1, math.ceil(wait))) if math.isfinite(wait) else "3600"}
