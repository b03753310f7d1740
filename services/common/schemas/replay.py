"""Replay on the wire: a page of a replay stream's records, as env's ``GET /v1/replay/{name}`` answers
it (evaluator scope). The item is the stored record itself (``services.common.replay.ReplayRecord``)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from services.common.replay import ReplayRecord

REPLAY_PAGE_DEFAULT = 1000
"""Records per page when the request names no ``limit``."""
REPLAY_PAGE_MAX = 5000
"""The largest ``limit`` a request may name (~1.5 MB of JSON at ~300 bytes a record)."""


class ReplayPage(BaseModel):
    items: list[ReplayRecord] = Field(description="the stream's records in stream (append) order")
    next_page_token: str | None = Field(
        default=None,
        description="pass as page_token for the next page (the stream entry id of this page's last record); "
        "null on the last page",
    )
