"""Wire models of remote evaluation (the evaluator service's ``/v1/submissions``, ``/v1/phases`` and
``/v1/leaderboard``): phases with hidden test scenes, submissions in two modes, results per room type.

Status vocabulary is EvalAI's (``submitted``, ``running``, ``finished``, ``failed``), with the failure's
category: ``timeout`` and ``policy_error`` are the policy's doing, ``infra_error`` the system's (it gives
the daily quota back)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field, computed_field, model_validator

from services.common.schemas.policy import Edge
from services.common.schemas.strict import StrictModel, fields_error

PhaseName = Literal["dev", "test", "final"]
Mode = Literal["policy_server", "client"]
SubmissionState = Literal["submitted", "running", "finished", "failed", "cancelled"]
FailureCategory = Literal["timeout", "policy_error", "infra_error"]
TERMINAL_SUBMISSION_STATES: frozenset[str] = frozenset({"finished", "failed", "cancelled"})
Encoding = Literal["json", "binary"]


class Phase(BaseModel):
    name: PhaseName
    description: str
    hidden: bool = Field(description="true: scenes generated from a seed only the server holds, never listed")
    available: bool = Field(description="false: the server has no hidden seed configured (test and final phases)")
    by_invitation: bool = Field(
        default=False,
        description="final: nobody submits to it; the organisers re-run the test board's top K there on scenes no "
        "test submission saw",
    )
    room_types: list[str]
    scenes_per_room_type: int
    budgets: list[float] = Field(description="each scene is played once per budget fraction")
    daily_quota: int = Field(description="submissions per participant and UTC day (infra failures excluded)")


class PhaseList(BaseModel):
    items: list[Phase]


class SubmissionCreate(StrictModel):
    phase: PhaseName
    mode: Mode
    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9 ._+-]{0,63}$", description="method name on the leaderboard")
    policy_url: str | None = Field(
        None,
        max_length=512,
        description="policy_server mode: the policy server's base URL (http://), or its websocket "
        "(ws://host:port/v1/ws); an allowed address",
    )
    encoding: Encoding = Field(default="json", description="how the evaluator sends observations to the policy server")
    submission_id: str | None = Field(
        None, pattern=r"^[a-z0-9][a-z0-9._-]{0,47}$", description="client-chosen id: resubmitting returns the same"
    )

    @model_validator(mode="after")
    def _url_with_mode(self) -> SubmissionCreate:
        if (self.mode == "policy_server") != (self.policy_url is not None):
            raise fields_error(("mode", "policy_url"), "policy_server mode needs a policy_url; client mode takes none")
        return self


_WHAT_TO_DO = {
    "timeout": "answer every call within the per-call timeout (and the whole submission within its limit): "
    "profile your policy's act on a scene of 128 objects, then resubmit",
    "policy_error": "fix what last_policy_error (and step_errors) say your server answered, check it with "
    "`ifr evaluate --policy-url ...` on the dev phase, then resubmit",
    "infra_error": "nothing on your side: the evaluation failed on ours, and its quota slot was given back; resubmit",
}


class Failure(BaseModel):
    category: FailureCategory
    message: str
    last_policy_error: str | None = Field(
        default=None, description="the last answer of the policy that was refused (a failed step), if any"
    )

    @computed_field  # type: ignore[prop-decorator]
    @property
    def what_to_do(self) -> str:
        """What the owner can do about it, by category."""
        return _WHAT_TO_DO[self.category]


class StepError(BaseModel):
    """A malformed answer of the policy, counted as a failed step of its episode."""

    task: int
    step: int
    reason: str


class RoomScores(BaseModel):
    room_type: str
    budget: float
    scenes: int
    precision: float
    recall: float
    f1: float
    mcc: float
    mean_interactions: float


class Task(BaseModel):
    """One episode of the submission: a scene of the phase at one budget (fixed order per phase)."""

    task: int
    scene_id: str
    room_type: str
    budget_fraction: float
    episode_id: str | None = Field(default=None, description="client mode: the env episode opened for this task")
    done: bool = False


class Submission(BaseModel):
    submission_id: str
    owner: str
    name: str
    phase: PhaseName
    mode: Mode
    policy_url: str | None = None
    policy_info: dict[str, Any] | None = Field(
        default=None, description="policy_server mode: the metadata the policy server gave at the handshake"
    )
    encoding: Encoding = "json"
    status: SubmissionState
    failure: Failure | None = None
    created_at: float
    started_at: float | None = None
    finished_at: float | None = None
    tasks_total: int
    tasks_done: int = 0
    evaluation_s: float = Field(default=0.0, description="evaluation time so far (the submission timeout's clock)")
    deadline_at: float | None = Field(default=None, description="client mode: predictions after this are refused")
    tasks: list[Task] = Field(default_factory=list, description="client mode: what to play, in order")
    results: list[RoomScores] = Field(default_factory=list, description="per room type and budget (finished only)")
    step_latency_ms: dict[str, float] | None = Field(
        default=None, description="policy_server mode, finished: step_ms_p50 / step_ms_p95 of the act calls, steps"
    )
    step_errors: list[StepError] = Field(default_factory=list, description="malformed answers (first 50)")
    step_errors_total: int = 0
    quota_day: str = Field(description="UTC day (YYYYMMDD) whose quota the submission counts in")
    queue_ahead: int | None = Field(
        default=None,
        description="while queued: evaluations before it (those running, then those queued earlier); read, not stored",
    )
    cancel_requested: bool = Field(
        default=False, description="its owner cancelled it while it ran: it ends at the next task"
    )


class FinalRun(StrictModel):
    top_k: int = Field(3, ge=1, le=50, description="how many of the test board's best participants to re-run")


class SubmissionPage(BaseModel):
    items: list[Submission]
    next_page_token: str | None = None


class PredictionCreate(StrictModel):
    edges: list[Edge] = Field(description="[trigger, responder] pairs of the predicted graph, ids < num_objects")


class PredictionAccepted(BaseModel):
    submission_id: str
    task: int
    tasks_left: int
    status: SubmissionState


class LeaderboardEntry(BaseModel):
    rank: int
    submission_id: str
    name: str
    participant: str
    mode: Mode
    finished_at: float
    scores: dict[str, float] = Field(description="'f1@0.2', 'mcc@0.1', 'interactions@0.2', ...: means over room types")
    rooms: list[RoomScores]


class Leaderboard(BaseModel):
    phase: PhaseName
    sort: str
    order: Literal["asc", "desc"]
    columns: list[str]
    items: list[LeaderboardEntry]
