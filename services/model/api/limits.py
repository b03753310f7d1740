"""Per-token inference limits of the model service: a rate (token bucket) and requests in flight,
both keyed by the token's subject, both 429 with ``Retry-After`` when exceeded. Without them one
participant can keep a replica's encoder busy for everyone (a 128-object prior costs ~2 s of CPU)."""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request

from services.common.auth import Principal, require
from services.common.limits import InFlightLimit, RateLimit


@dataclass
class InferenceLimits:
    rate: RateLimit
    in_flight: InFlightLimit

    @classmethod
    def per_minute(cls, per_minute: float, burst: int, in_flight: int) -> InferenceLimits:
        return cls(RateLimit(per_minute / 60, burst, what="inference requests"), InFlightLimit(in_flight))


async def inference_slot(
    request: Request, principal: Annotated[Principal, Depends(require("participant"))]
) -> AsyncIterator[Principal]:
    """The caller's principal, once its token is within both limits; the slot is held to the end of
    the request. Only participants are limited: evaluators and admins are the system's own services
    (the orchestrator's rollouts) and its operators."""
    limits: InferenceLimits = request.app.state.inference_limits
    if principal.has("evaluator"):
        yield principal
        return
    limits.rate.take(principal.subject)
    async with limits.in_flight.hold(principal.subject):
        yield principal


InferenceDep = Annotated[Principal, Depends(inference_slot)]
