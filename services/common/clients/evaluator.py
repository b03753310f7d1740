"""Typed client of the evaluator service (remote evaluation): phases, submissions, client-mode tasks
and the leaderboard. A participant's token for its own submissions; the leaderboard needs none."""

from __future__ import annotations

from typing import Any

from services.common.http_client import Call, ServiceClient, segment
from services.common.schemas.episodes import Episode
from services.common.schemas.submissions import (
    FinalRun,
    Leaderboard,
    LeaderboardEntry,
    PhaseList,
    PredictionAccepted,
    PredictionCreate,
    Submission,
    SubmissionCreate,
    SubmissionPage,
)


class _Calls:
    @staticmethod
    def phases() -> Call[PhaseList]:
        return Call("GET", "/v1/phases", PhaseList)

    @staticmethod
    def submit(request: SubmissionCreate) -> Call[Submission]:
        return Call("POST", "/v1/submissions", Submission, request)

    @staticmethod
    def submission(submission_id: str) -> Call[Submission]:
        return Call("GET", f"/v1/submissions/{segment(submission_id)}", Submission)

    @staticmethod
    def run_final(top_k: int) -> Call[SubmissionPage]:
        return Call("POST", "/v1/phases/final/run", SubmissionPage, FinalRun(top_k=top_k))

    @staticmethod
    def cancel(submission_id: str) -> Call[Submission]:
        return Call("POST", f"/v1/submissions/{segment(submission_id)}/cancel", Submission)

    @staticmethod
    def submissions(limit: int, page_token: str | None) -> Call[SubmissionPage]:
        params: dict[str, Any] = {"limit": limit, **({"page_token": page_token} if page_token else {})}
        return Call("GET", "/v1/submissions", SubmissionPage, params=params)

    @staticmethod
    def open_task(submission_id: str, task: int) -> Call[Episode]:
        return Call("POST", f"/v1/submissions/{segment(submission_id)}/tasks/{task}/episode", Episode)

    @staticmethod
    def predict(submission_id: str, task: int, edges: list[list[int]]) -> Call[PredictionAccepted]:
        body = PredictionCreate(edges=[[int(i), int(j)] for i, j in edges])
        path = f"/v1/submissions/{segment(submission_id)}/tasks/{task}/prediction"
        return Call("POST", path, PredictionAccepted, body)

    @staticmethod
    def leaderboard(phase: str, sort: str | None, order: str | None) -> Call[Leaderboard]:
        params = {k: v for k, v in {"phase": phase, "sort": sort, "order": order}.items() if v is not None}
        return Call("GET", "/v1/leaderboard", Leaderboard, params=params)

    @staticmethod
    def leaderboard_entry(submission_id: str) -> Call[LeaderboardEntry]:
        return Call("GET", f"/v1/leaderboard/{segment(submission_id)}", LeaderboardEntry)


class EvaluatorClient(ServiceClient):
    def phases(self) -> PhaseList:
        return self.call(_Calls.phases())

    def submit(self, request: SubmissionCreate) -> Submission:
        """A participant token; over the daily quota: ApiError 429 ``quota_exceeded``."""
        return self.call(_Calls.submit(request))

    def submission(self, submission_id: str) -> Submission:
        return self.call(_Calls.submission(submission_id))

    def cancel(self, submission_id: str) -> Submission:
        return self.call(_Calls.cancel(submission_id))

    def run_final(self, top_k: int = 3) -> SubmissionPage:
        """Admin: the test board's top ``top_k`` participants re-run on the final phase's scenes."""
        return self.call(_Calls.run_final(top_k))

    def submissions(self, limit: int = 50, page_token: str | None = None) -> SubmissionPage:
        return self.call(_Calls.submissions(limit, page_token))

    def open_task(self, submission_id: str, task: int) -> Episode:
        """Client mode: the env episode of ``task`` (play it on the env service with the same token)."""
        return self.call(_Calls.open_task(submission_id, task))

    def predict(self, submission_id: str, task: int, edges: list[list[int]]) -> PredictionAccepted:
        return self.call(_Calls.predict(submission_id, task, edges))

    def leaderboard(self, phase: str = "dev", sort: str | None = None, order: str | None = None) -> Leaderboard:
        return self.call(_Calls.leaderboard(phase, sort, order))

    def leaderboard_entry(self, submission_id: str) -> LeaderboardEntry:
        return self.call(_Calls.leaderboard_entry(submission_id))
