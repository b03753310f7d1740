"""Typed clients of the orchestrator (sync and asyncio): explore-train runs, and (sync) remote
evaluation: phases, submissions, client-mode tasks and the leaderboard. Both send the same ``Call``
descriptions, so they cannot drift apart."""

from __future__ import annotations

from typing import Any

from services.common.http_client import AsyncServiceClient, Call, ServiceClient, segment
from services.common.schemas.episodes import Episode
from services.common.schemas.runs import RunLogs, RunPage, RunRequest, RunStatus
from services.common.schemas.submissions import (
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
    def start_run(request: RunRequest) -> Call[RunStatus]:
        return Call("POST", "/v1/runs", RunStatus, request)

    @staticmethod
    def run(run_id: str) -> Call[RunStatus]:
        return Call("GET", f"/v1/runs/{run_id}", RunStatus)

    @staticmethod
    def runs(limit: int) -> Call[RunPage]:
        return Call("GET", "/v1/runs", RunPage, params={"limit": limit})

    @staticmethod
    def run_logs(run_id: str) -> Call[RunLogs]:
        return Call("GET", f"/v1/runs/{run_id}/logs", RunLogs)

    @staticmethod
    def stop_run(run_id: str) -> Call[RunStatus]:
        return Call("POST", f"/v1/runs/{run_id}/stop", RunStatus)


class _SubmissionCalls:
    @staticmethod
    def submit(request: SubmissionCreate) -> Call[Submission]:
        return Call("POST", "/v1/submissions", Submission, request)

    @staticmethod
    def submission(submission_id: str) -> Call[Submission]:
        return Call("GET", f"/v1/submissions/{segment(submission_id)}", Submission)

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


class OrchestratorClient(ServiceClient):
    def start_run(self, request: RunRequest) -> RunStatus:
        """Needs an evaluator token; a known ``run_id`` returns that run."""
        return self.call(_Calls.start_run(request))

    def run(self, run_id: str) -> RunStatus:
        return self.call(_Calls.run(run_id))

    def runs(self, limit: int = 50) -> RunPage:
        return self.call(_Calls.runs(limit))

    def run_logs(self, run_id: str) -> RunLogs:
        return self.call(_Calls.run_logs(run_id))

    def stop_run(self, run_id: str) -> RunStatus:
        return self.call(_Calls.stop_run(run_id))

    # --- remote evaluation ---
    def phases(self) -> PhaseList:
        return self.call(Call("GET", "/v1/phases", PhaseList))

    def submit(self, request: SubmissionCreate) -> Submission:
        """A participant token; over the daily quota: ApiError 429 ``quota_exceeded``."""
        return self.call(_SubmissionCalls.submit(request))

    def submission(self, submission_id: str) -> Submission:
        return self.call(_SubmissionCalls.submission(submission_id))

    def submissions(self, limit: int = 50, page_token: str | None = None) -> SubmissionPage:
        return self.call(_SubmissionCalls.submissions(limit, page_token))

    def open_task(self, submission_id: str, task: int) -> Episode:
        """Client mode: the env episode of ``task`` (play it on the env service with the same token)."""
        return self.call(_SubmissionCalls.open_task(submission_id, task))

    def predict(self, submission_id: str, task: int, edges: list[list[int]]) -> PredictionAccepted:
        return self.call(_SubmissionCalls.predict(submission_id, task, edges))

    def leaderboard(self, phase: str = "dev", sort: str | None = None, order: str | None = None) -> Leaderboard:
        return self.call(_SubmissionCalls.leaderboard(phase, sort, order))

    def leaderboard_entry(self, submission_id: str) -> LeaderboardEntry:
        return self.call(_SubmissionCalls.leaderboard_entry(submission_id))


class AsyncOrchestratorClient(AsyncServiceClient):
    async def start_run(self, request: RunRequest) -> RunStatus:
        return await self.call(_Calls.start_run(request))

    async def run(self, run_id: str) -> RunStatus:
        return await self.call(_Calls.run(run_id))

    async def runs(self, limit: int = 50) -> RunPage:
        return await self.call(_Calls.runs(limit))

    async def run_logs(self, run_id: str) -> RunLogs:
        return await self.call(_Calls.run_logs(run_id))

    async def stop_run(self, run_id: str) -> RunStatus:
        return await self.call(_Calls.stop_run(run_id))
