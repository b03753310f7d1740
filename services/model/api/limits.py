"""Per-token inference limits of the model service: a rate (token bucket) and requests in flight,
both keyed by the token's subject, both 429 with ``Retry-After`` when exceeded. Without them one
participant can keep a replica's encoder busy for everyone (a 128-object prior costs ~2 s of CPU).

A token may carry limits of its own, written into it by an admin (``services.common.auth.TokenLimits``,
``ifr token issue --inference-per-minute N --inference-burst B --inference-in-flight F``): a training-fit
token for an RL researcher stepping the gym env, without raising everyone's."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from typing import Annotated

from fastapi import Depends, Request

from services.common.auth import Principal, TokenLimits, require
from services.common.limits import InFlightLimit, RateLimit


@dataclass
class InferenceLimits:
    rate: RateLimit
    in_flight: InFlightLimit
    _own: dict[TokenLimits, InferenceLimits] = field(default_factory=dict)  # tokens' own limits, by value

    @classmethod
    def per_minute(cls, per_minute: float, burst: int, in_flight: int) -> InferenceLimits:
        return cls(RateLimit(per_minute / 60, burst, what="inference requests"), InFlightLimit(in_flight))

    def of(self, principal: Principal) -> InferenceLimits:
        """The limits ``principal``'s requests meet: its token's own, else these."""
        own = principal.limits
        if own is None:
            return self
        if own not in self._own:
            if len(self._own) > 1_000:  # distinct limit values are few (an admin's choices); bound anyway
                self._own.clear()
            self._own[own] = InferenceLimits.per_minute(own.per_minute, own.burst, own.in_flight)
        return self._own[own]


@asynccontextmanager
async def held(limits: InferenceLimits, principal: Principal) -> AsyncIterator[None]:
    """One request of ``principal`` within its limits (its token's own, else ``limits``), held to the end
    of the block. Only participants are limited: evaluators and admins are the system's own services
    (the orchestrator's rollouts) and its operators. REST routes and the session websocket both use it."""
    if principal.has("evaluator"):
        yield
        return
    own = limits.of(principal)
    own.rate.take(principal.subject)
    async with own.in_flight.hold(principal.subject):
        yield


async def inference_slot(
    request: Request, principal: Annotated[Principal, Depends(require("participant"))]
) -> AsyncIterator[Principal]:
    """The caller's principal, once its token is within both limits; the slot is held to the end of
    the request."""
    async with held(request.app.state.inference_limits, principal):
        yield principal


InferenceDep = Annotated[Principal, Depends(inference_slot)]
