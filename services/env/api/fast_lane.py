"""The interaction's fast lane: ``POST /v1/episodes/{id}/interactions`` served without FastAPI's
routing, dependency solving and body validation, which were most of the server time of the hot path
(``bench/bench_env.py`` prints both, and the framework's ceiling, side by side).

It takes only the request the route would accept as it is: a body that is exactly
``{"object_id": <int >= 0>}`` sent as JSON, a bearer token, an episode in the process cache of its
owner (or of an evaluator), an object id in range, the scene in cache. Anything else goes on to the
FastAPI route unchanged, body included, so the route stays the one definition of every refusal (and
of the documented schema). What the lane answers itself it answers through the route's own functions:
the same authorisation, ``EpisodeStore.interact`` and the same result JSON, and the same error shapes
for what only the interaction can tell (409 closed or spent, 404 gone, 503 Redis down).
"""

from __future__ import annotations

import json
import re

from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from services.common.auth import authorise, may_access, parse_bearer
from services.common.errors import REDIS_OUTAGES, ApiError, api_error_response, redis_down_response
from services.env.api.episodes import INTERACTION_PATH, result_json, router
from services.env.episodes import EpisodeStore
from services.env.scenes import SceneCache

_PATH = re.compile(r"^/v1/episodes/([^/]+)/interactions$")
# named in the scope, as routing would, for the metrics' route label
_ROUTE = next(r for r in router.routes if getattr(r, "path", None) == INTERACTION_PATH)


class InteractionLane:
    """ASGI middleware, innermost: it sees what the body limit and the request context let through."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        match = _PATH.match(scope["path"]) if scope["type"] == "http" and scope["method"] == "POST" else None
        if match is None or scope.get("root_path"):
            await self.app(scope, receive, send)
            return
        messages, body = await _read_body(receive)
        request = _parse(scope, body) if body is not None else None
        if request is not None:
            response = await _serve(scope, match.group(1), *request)
            if response is not None:
                scope["route"] = _ROUTE
                await response(scope, receive, send)
                return
        await self.app(scope, _replay(messages, receive), send)


async def _read_body(receive: Receive) -> tuple[list[Message], bytes | None]:
    """Every message up to the body's end, and the body (None if the client left on the way)."""
    messages: list[Message] = []
    chunks: list[bytes] = []
    while True:
        message = await receive()
        messages.append(message)
        if message["type"] != "http.request":
            return messages, None
        chunks.append(message.get("body", b""))
        if not message.get("more_body", False):
            return messages, b"".join(chunks)


def _replay(messages: list[Message], receive: Receive) -> Receive:
    pending = list(messages)

    async def replayed() -> Message:
        return pending.pop(0) if pending else await receive()

    return replayed


def _parse(scope: Scope, body: bytes) -> tuple[str, int] | None:
    """(authorization header, object id) of a request the route would take as it is, else None."""
    content_type = authorization = None
    for key, value in scope["headers"]:
        if key == b"content-type" and content_type is None:
            content_type = value
        elif key == b"authorization" and authorization is None:
            authorization = value.decode("latin-1")
    if content_type != b"application/json" or authorization is None:
        return None
    try:
        parsed = json.loads(body)
    except ValueError:
        return None
    if type(parsed) is not dict or len(parsed) != 1:
        return None
    object_id = parsed.get("object_id")
    if type(object_id) is not int or object_id < 0:  # strict: neither a bool nor "5" is an int here
        return None
    return authorization, object_id


async def _serve(scope: Scope, episode_id: str, authorization: str, object_id: int) -> Response | None:
    """The route's answer, or None where the route must answer (it would refuse, or must load)."""
    state = scope["app"].state
    episodes: EpisodeStore = state.episodes
    scenes: SceneCache = state.scenes
    try:
        principal = await authorise(state, parse_bearer(authorization), "participant")
    except ApiError:
        return None
    facts = episodes.cached_facts(episode_id)
    if facts is None or not may_access(principal, facts.owner) or object_id >= facts.num_objects:
        return None
    loaded = scenes.get(facts.scene_id)
    if loaded is None:
        return None
    changed_json, changed_ids = loaded.row(object_id)
    try:
        outcome = await episodes.interact(facts, object_id, changed_json, changed_ids)
    except ApiError as exc:
        return api_error_response(exc)
    except REDIS_OUTAGES as exc:
        return redis_down_response(exc)
    return Response(result_json(episode_id, object_id, outcome), media_type="application/json")
