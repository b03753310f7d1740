"""Typed clients of the orchestrator (sync and asyncio): explore-train runs. Both send the same ``Call``
descriptions, so they cannot drift apart. Remote evaluation (submissions, the leaderboard) is the
evaluator service's: ``services.common.clients.evaluator``."""

from __future__ import annotations

from services.common.http_client import AsyncServiceClient, Call, ServiceClient
from services.common.schemas.runs import RunLogs, RunPage, RunRequest, RunStatus


class _Calls:
    @staticmethod
    def start_run(request: RunRequest) -> Call[RunStatus]:
        return Call("POST", "/v1/runs", RunStatus, request)

    @staticmethod
    def run(run_id: str) -> Call[RunStatus]:
        return Call("GET", f"/v1/runs/{run_id}", RunStatus)

    @staticmethod
    def runs(limit: int, active: bool) -> Call[RunPage]:
        params: dict[str, object] = {"limit": limit}
        if active:
            params["active"] = "true"
        return Call("GET", "/v1/runs", RunPage, params=params)

    @staticmethod
    def run_logs(run_id: str) -> Call[RunLogs]:
        return Call("GET", f"/v1/runs/{run_id}/logs", RunLogs)

    @staticmethod
    def stop_run(run_id: str) -> Call[RunStatus]:
        return Call("POST", f"/v1/runs/{run_id}/stop", RunStatus)


class OrchestratorClient(ServiceClient):
    def start_run(self, request: RunRequest) -> RunStatus:
        """Needs an evaluator token; a known ``run_id`` returns that run."""
        return self.call(_Calls.start_run(request))

    def run(self, run_id: str) -> RunStatus:
        return self.call(_Calls.run(run_id))

    def runs(self, limit: int = 50, active: bool = False) -> RunPage:
        """Newest first; ``active``: only the runs queued or running, in the order the workers take them up."""
        return self.call(_Calls.runs(limit, active))

    def run_logs(self, run_id: str) -> RunLogs:
        return self.call(_Calls.run_logs(run_id))

    def stop_run(self, run_id: str) -> RunStatus:
        return self.call(_Calls.stop_run(run_id))


class AsyncOrchestratorClient(AsyncServiceClient):
    async def start_run(self, request: RunRequest) -> RunStatus:
        return await self.call(_Calls.start_run(request))

    async def run(self, run_id: str) -> RunStatus:
        return await self.call(_Calls.run(run_id))

    async def runs(self, limit: int = 50, active: bool = False) -> RunPage:
        return await self.call(_Calls.runs(limit, active))

    async def run_logs(self, run_id: str) -> RunLogs:
        return await self.call(_Calls.run_logs(run_id))

    async def stop_run(self, run_id: str) -> RunStatus:
        return await self.call(_Calls.stop_run(run_id))
