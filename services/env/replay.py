"""Reading a replay stream a page at a time, for ``GET /v1/replay/{name}``. Env is the one writer of
replay (``episodes.py``: each record is appended exactly once per interaction that spends the
budget); clients read it through this route and never open Redis themselves.

A page token is the stream entry id of the previous page's last record, so pages stay consistent while
a run keeps appending: records added meanwhile come on later pages, in stream order."""

from __future__ import annotations

import re
from typing import Any

from services.common.errors import ApiError
from services.common.redis_client import RedisClient
from services.common.replay import STREAM_FIELD, ReplayRecord, stream_key
from services.common.schemas.replay import ReplayPage

_ENTRY_ID = re.compile(r"([0-9]{1,20})-([0-9]{1,20})")  # a stream entry id, <ms>-<seq>, each a uint64
_UINT64 = 2**64


def _after(token: str) -> tuple[int, int] | None:
    """The entry id ``token`` names as (ms, seq), or None if it is not one Redis could have given."""
    match = _ENTRY_ID.fullmatch(token)
    if match is None:
        return None
    ms, seq = int(match[1]), int(match[2])
    return (ms, seq) if ms < _UINT64 and seq < _UINT64 else None


def _next_id(ms: int, seq: int) -> str | None:
    """The smallest entry id after ms-seq (None after the largest): an inclusive start, so no XRANGE
    can fail on the exclusive form's edge."""
    if seq + 1 < _UINT64:
        return f"{ms}-{seq + 1}"
    return f"{ms + 1}-0" if ms + 1 < _UINT64 else None


async def replay_page(redis: RedisClient, name: str, *, limit: int, page_token: str | None) -> ReplayPage:
    """Up to ``limit`` records after ``page_token`` (from the start without one). 404 for a stream that
    does not exist; 422 for a token this route never gave: not an entry id, or not an entry of the
    stream (made up, from another stream, or trimmed away since by the stream's retention)."""
    start: str | None = "-"
    if page_token is not None:
        after = _after(page_token)
        if after is None:
            raise _bad_token()
        start = _next_id(*after)
    key = stream_key(name)
    async with redis.pipeline(transaction=True) as pipe:  # one snapshot: the token's entry and the page
        pipe.exists(key)
        if page_token is not None:
            pipe.xrange(key, min=page_token, max=page_token, count=1)
        if start is not None:
            pipe.xrange(key, min=start, max="+", count=limit + 1)
        replies: list[Any] = await pipe.execute()
    if not replies[0]:
        raise ApiError.for_field(404, "replay_not_found", "name", f"no replay stream {name!r}")
    if page_token is not None and not replies[1]:
        raise _bad_token()
    entries = replies[-1] if start is not None else []
    page = entries[:limit]
    items = [ReplayRecord.model_validate_json(fields[STREAM_FIELD]) for _, fields in page]
    next_token = page[-1][0].decode() if len(entries) > limit else None
    return ReplayPage(items=items, next_page_token=next_token)


def _bad_token() -> ApiError:
    return ApiError.for_field(422, "validation_error", "page_token", "not a token this stream's pages gave")
