"""Wire models of the orchestrator's explore-train runs: what starting one takes and what its status
shows. States are Ray Jobs' vocabulary (api-conventions), like the model service's training jobs:
PENDING (queued: no worker has started it yet), RUNNING, then SUCCEEDED, FAILED or STOPPED. A run waiting
for a worker (PENDING, or RUNNING but driven by no process, say after a restart with fewer workers)
says how many active runs are ahead of it in ``queue_position``."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field, model_validator

from services.common.schemas.models import SEED_MAX, TERMINAL_JOB_STATES, JobState
from services.common.schemas.strict import StrictModel, fields_error

RunState = JobState
TERMINAL_RUN_STATES = TERMINAL_JOB_STATES
ACTIVE_RUN_STATES: frozenset[str] = frozenset({"PENDING", "RUNNING"})
RoomTypeName = Literal["kitchen", "bathroom", "bedroom", "living_room"]
Phase = Literal["BASELINE", "EXPLORE", "TRAIN", "PROMOTE", "UPDATE_POLICY", "EVALUATE", "DONE"]


class RunRequest(StrictModel):
    """An explore-train run (docs/reference.md, Replay and loops): ``loops`` x (explore ``interactions_per_loop`` over
    the training scenes, train BR then SR on all replay so far, promote, update the policy)."""

    run_id: str | None = Field(
        default=None,
        pattern=r"^[a-z0-9][a-z0-9._-]{0,47}$",
        description="client-chosen id: resubmitting the same id returns the same run",
    )
    room_types: list[RoomTypeName] = Field(default=["bathroom"], min_length=1, description="one room type, or several")
    loops: int = Field(default=5, ge=1, le=100)
    interactions_per_loop: int = Field(default=1000, ge=1, le=1_000_000, description="spread over the training scenes")
    policy: Literal["ppo", "random"] = Field(default="ppo", description="'random': uniform picks, never updated")
    ppo_setting: Literal["gae", "release"] = Field(
        default="release",
        description="'release' (the default: it won, see the README): discount 0, no entropy, 10% random "
        "actions; 'gae': discounted PPO (0.99) with GAE (0.95) and an entropy bonus (0.01)",
    )
    seed: int = Field(default=0, ge=0, le=SEED_MAX - 1000, description="loop k's training job takes seed + k")
    base_version: str | None = Field(
        default=None,
        description="explore the first loop with (and, without net_preset, train from) this model version; "
        "default: the served one, or with net_preset the random init its first job starts from",
    )
    net_preset: Literal["cpu", "paper", "tiny"] | None = Field(
        default=None,
        description="train from scratch: a random init of this NetConfig preset (seed = the run's), which the "
        "first loop also explores with; default: train on from the served version",
    )
    net_overrides: dict[str, Any] = Field(
        default_factory=dict,
        description="NetConfig fields over the preset (e.g. {'edge_init': 'all_ones'} for Abla-NoBinaryPrior); "
        "needs net_preset",
    )
    epochs: int = Field(default=8, ge=1, le=1000, description="training epochs per loop (BR, then SR)")
    precision: Literal["auto", "float32", "bfloat16"] = Field(
        default="auto",
        description="the training jobs' arithmetic: auto = bfloat16 autocast where the model service's CPU "
        "multiplies bfloat16 natively (AMX / AVX512-BF16: about 1.5x faster), else float32 (emulated bfloat16 "
        "is about 6x slower); README, Speed",
    )
    rollout_workers: int = Field(
        default=1,
        ge=1,
        le=64,
        description="EXPLORE plays this many scenes at once on Ray actors (each calls env and model over HTTP; "
        "replay stays once per interaction; a lost actor's scene is replayed by another); > 1 needs the "
        "orchestrator on a Ray cluster (IFR_RAY_ADDRESS). With more than one, how a loop's budget splits "
        "over scenes depends on the order they finish",
    )
    train_workers: int = Field(
        default=1,
        ge=1,
        le=64,
        description="BR training on this many Ray Train workers per job (the job request's `train_workers`): "
        "the same steps as one process, up to float rounding; > 1 needs a Ray cluster (IFR_RAY_ADDRESS)",
    )
    promote: bool | Literal["force"] = Field(
        default=True,
        description="true: each loop's version is served only if its validation F1 (the run's validation "
        "scenes and budget) is at least the served model's, measured on the same scenes (a run of one room "
        "type competes with that room type's specialist, else with the default); 'force' (admin token): "
        "served whatever it scores; false: the run's versions stay in the store unserved (explored with by "
        "pinning)",
    )
    train: bool = Field(
        default=True, description="false: explore and update the policy only, against the fixed first version"
    )
    max_train_scenes: int | None = Field(
        default=None, ge=1, description="use only this many training scenes per room type"
    )
    validation_scenes: int = Field(default=10, ge=1, le=100, description="training-split scenes held out per room type")
    validation_budget_fraction: float = Field(default=0.2, gt=0.0, le=1.0, description="adaptation budget when scoring")

    @model_validator(mode="after")
    def _overrides_need_a_preset(self) -> RunRequest:
        if self.net_overrides and self.net_preset is None:
            raise fields_error(("net_overrides", "net_preset"), "net_overrides needs net_preset")
        return self


class LoopSummary(BaseModel):
    loop: int
    interactions: int
    scenes: int
    mean_reward: float = Field(description="mean reward per decision (stops count 0)")
    model_version: str | None = None
    model_loss: float | None = Field(default=None, description="the training job's last epoch loss")
    validation_f1: float | None = None
    validation_mcc: float | None = None
    served_f1: float | None = Field(default=None, description="the served model's validation F1 it was compared with")
    promoted: bool | None = Field(default=None, description="whether this loop's version became the served one")
    policy: dict[str, float] = Field(default_factory=dict, description="PPO's losses/* and charts/* figures")
    explore_s: float = 0.0
    rollout_workers: int = Field(default=1, description="how many workers played this loop's scenes")
    rollout_nodes: list[str] = Field(default_factory=list, description="the Ray nodes they ran on (empty in-process)")
    train_s: float = 0.0
    update_s: float = 0.0


class RunStatus(BaseModel):
    run_id: str
    owner: str
    status: RunState
    message: str | None = None
    request: RunRequest
    created_at: float
    started_at: float | None = None
    finished_at: float | None = None
    stop_requested: bool = False
    queue_position: int | None = Field(
        default=None,
        description="while the run waits for a worker: how many active runs are ahead of it (running ones "
        "first, then queued ones by creation time); None while a worker drives it and once it ended",
    )
    phase: Phase = "BASELINE"
    loop: int = Field(default=0, description="the loop in progress (0-based)")
    interactions_spent: int = Field(default=0, description="in the loop in progress")
    interactions_total: int = Field(default=0, description="over the whole run")
    replay_stream: str
    model_version: str | None = Field(default=None, description="the version the loop in progress explores with")
    policy_version: str | None = None
    job_id: str | None = Field(default=None, description="the model-service training job of the loop in progress")
    job_attempt: int = 0
    candidate_version: str | None = Field(default=None, description="the version that job wrote, to be promoted")
    baseline_f1: float | None = Field(default=None, description="validation F1 of the version the run started from")
    validation_f1: float | None = Field(default=None, description="after the last finished loop")
    mean_reward: float | None = Field(default=None, description="of the last finished loop")
    loops: list[LoopSummary] = Field(default_factory=list)
    eta_s: float | None = Field(default=None, description="estimated seconds to the end")


class RunPage(BaseModel):
    items: list[RunStatus]


class RunLogs(BaseModel):
    run_id: str
    logs: str
