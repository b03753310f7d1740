"""Wire models of the model service: priors, posteriors, robot sessions, training jobs, model versions.

A scene is named by its env-service id or sent inline (a robot's own segmented objects). Shapes are
checked against the serving network at the route (the point count depends on the model version).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field, model_validator

from services.common.adaptation import DECISION_THRESHOLD, STOP_THRESHOLD
from services.common.budget import DEFAULT_BUDGET_FRACTION
from services.common.codec import Array
from services.common.schemas.frame import ObjectScales, RoomCentres, UnitClouds
from services.common.schemas.scenes import RoomType, SceneId
from services.common.schemas.strict import StrictModel, fields_error

JobState = Literal["PENDING", "RUNNING", "SUCCEEDED", "FAILED", "STOPPED"]
TERMINAL_JOB_STATES: frozenset[str] = frozenset({"SUCCEEDED", "FAILED", "STOPPED"})
StopReason = Literal["confident", "budget_spent", "all_touched"]


SEED_MAX = 2**32 - 1
"""Seeds are what torch and numpy take (a larger integer overflows torch.manual_seed)."""


class InlineScene(StrictModel):
    """A scene carried in the request: N objects, P points each (P as the model's config says), in the
    env service's frame (``schemas.frame``): unit clouds placed by centres and sized by scales."""

    points: UnitClouds = Field(description="FP32 [N, P, 3]: zero-centred, unit-sized clouds (P = 2048 by default)")
    centres: RoomCentres = Field(description="FP32 [N, 3]: object centres, metres")
    scales: ObjectScales = Field(description="FP32 [N]: isotropic scales, metres")
    room_type: RoomType | None = Field(
        default=None, description="the room the scene is in, if known: its specialist answers (else the default)"
    )


class SceneInput(StrictModel):
    """Exactly one of ``scene_id`` (an env-service scene, fetched and cached) or ``scene`` (inline)."""

    scene_id: SceneId | None = Field(None, description="an env-service scene id, e.g. kitchen-test-0003")
    scene: InlineScene | None = None
    model_version: str | None = Field(None, description="pin a version; default: the promoted one")

    @model_validator(mode="after")
    def _one_scene(self) -> SceneInput:
        if (self.scene_id is None) == (self.scene is None):
            raise fields_error(("scene_id", "scene"), "give exactly one of scene_id or scene")
        return self


class EdgeInit(StrictModel):
    """This request's GCN edge initialisation instead of the version's own (docs/reference.md, SR-Net and
    its edges; evaluation only: the edge-initialisation ablation and Abla-NoBinaryPrior). ``gamma`` defaults
    to the version's."""

    mode: Literal["br_prior", "all_ones", "distance_only", "prior_only"]
    gamma: float | None = Field(None, gt=0.0, le=1.0)


class PriorRequest(SceneInput):
    edge_init: EdgeInit | None = None
    return_features: bool = Field(default=False, description="also return the encoder's per-object features")
    raw: bool = Field(
        default=False,
        description="the networks' own probabilities, before the version's calibration (for fitting one)",
    )


class PriorResponse(BaseModel):
    model_version: str
    route: str = Field(
        default="default",
        description="which model answered: 'pinned' (the request named model_version), a room type (that "
        "room type's specialist) or 'default' (the generalist)",
    )
    trained: bool = Field(description="false for a randomly initialised version")
    num_objects: int
    binary_prior: Array = Field(description="FP32 [N, N]: R^b, BR-Prior-Net's r^b_ij")
    scene_prior: Array = Field(description="FP32 [N, N]: R^s, SR-Prior-Net's r_ij (no observed rows)")
    reused_features: bool = Field(description="true when the scene's encodings came from the cache")
    features: Array | None = Field(None, description="FP32 [N, F]: the encoder's features (return_features)")


class Observation(StrictModel):
    """One interaction: acting on ``object_id`` changed exactly the objects in ``changed`` (row i)."""

    object_id: int = Field(ge=0)
    changed: list[int] = Field(description="ids j with e_ij = 1 (required: [] when nothing changed)")


class PosteriorRequest(SceneInput):
    observed: list[Observation] = Field(default_factory=list, description="rows observed so far")
    tau: float = Field(DECISION_THRESHOLD, gt=0.0, lt=1.0, description="final graph is R > tau")
    edge_init: EdgeInit | None = None
    return_features: bool = Field(default=False, description="also return the encoder's per-object features")
    raw: bool = Field(
        default=False,
        description="the networks' own probabilities, before the version's calibration (for fitting one)",
    )


class PosteriorResponse(BaseModel):
    model_version: str
    route: str = Field(
        default="default",
        description="which model answered: 'pinned' (the request named model_version), a room type (that "
        "room type's specialist) or 'default' (the generalist)",
    )
    trained: bool
    num_objects: int
    posterior: Array = Field(description="FP32 [N, N]: R^(t), observed rows written in")
    graph: Array = Field(description="BOOL [N, N]: posterior > tau")
    tau: float
    features: Array | None = Field(None, description="FP32 [N, F]: the encoder's features (return_features)")


class SessionCreate(SceneInput):
    budget: int | None = Field(None, ge=0, description="interactions allowed (capped at N); default 10% of N")
    budget_fraction: float | None = Field(None, gt=0.0, le=1.0, description="or a fraction of N (1.0: no limit)")
    stop_threshold: float = Field(STOP_THRESHOLD, gt=0.0, lt=0.5)
    tau: float = Field(DECISION_THRESHOLD, gt=0.0, lt=1.0)
    rule: Literal["auto", "uncertainty", "information_gain"] = Field(
        default="auto",
        description="which object to touch next: the paper's uncertainty max_j min(r, 1 - r), the expected "
        "information gain (a row's entropy), or auto: the rule the model's card chose on validation scenes "
        "(the paper's when it says none); the stop rule is the paper's either way",
    )

    @model_validator(mode="after")
    def _one_budget(self) -> SessionCreate:
        if self.budget is not None and self.budget_fraction is not None:
            raise fields_error(("budget", "budget_fraction"), "give at most one of budget or budget_fraction")
        return self

    def budget_spec(self) -> tuple[int | None, float | None]:
        """(count, fraction) for ``interaction_budget``; neither given: the system's default."""
        if self.budget is None and self.budget_fraction is None:
            return None, DEFAULT_BUDGET_FRACTION
        return self.budget, self.budget_fraction


class SessionState(BaseModel):
    """A robot session after its last update: the belief, the graph it implies and what to do next."""

    session_id: str
    owner: str
    model_version: str = Field(description="the version the session started with; it keeps answering")
    route: str = Field(
        default="default",
        description="which model answered: 'pinned' (the request named model_version), a room type (that "
        "room type's specialist) or 'default' (the generalist)",
    )
    trained: bool
    num_objects: int
    steps: int = Field(description="interactions observed so far")
    touched: list[int]
    belief: Array = Field(description="FP32 [N, N]: the prior, then the posterior after each observation")
    graph: Array = Field(description="BOOL [N, N]: belief > tau")
    next_object: int | None = Field(description="the object to act on next (None when stopping)")
    rule: str = Field(default="uncertainty", description="the rule that picked next_object")
    stop: bool
    reason: StopReason | None
    uncertainty: float = Field(description="max_j min(r_ij, 1 - r_ij) of the next (or best left) object")
    budget: int | None
    budget_left: int | None
    stop_threshold: float
    tau: float
    expires_at: float = Field(description="unix time after which an idle session is gone")


class JobRequest(StrictModel):
    """A training job on a replay stream (docs/reference.md, Replay and loops)."""

    job_id: str | None = Field(
        None,
        pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$",
        description="client-chosen id: resubmitting the same request returns the same job",
    )
    kind: Literal["br", "sr", "both"] = Field(description="train BR-Prior-Net, SR-Net, or BR then SR")
    replay_stream: str = Field(pattern=r"^[a-z0-9][a-z0-9._-]{0,63}$", description="ifr:replay:{<name>}")
    epochs: int = Field(8, ge=1, le=1000)
    seed: int = Field(0, ge=0, le=SEED_MAX, description="torch and numpy seed of the job")
    batch_size: int | None = Field(
        None, ge=1, le=1 << 20, description="at most this many BR pairs per optimiser step (None: all of the step's)"
    )
    scenes_per_step: int = Field(
        1, ge=1, le=1024, description="scenes per BR optimiser step: all their observed pairs, each cloud encoded once"
    )
    train_workers: int = Field(
        1,
        ge=1,
        le=64,
        description="BR training data-parallel on this many Ray Train workers (gloo): each step's clouds split "
        "among them, BatchNorm statistics all-reduced, gradients summed (the step of one process, up to float "
        "rounding); 1: in the job's own process. > 1 needs the model service on a Ray cluster (IFR_RAY_ADDRESS)",
    )
    precision: Literal["auto", "float32", "bfloat16"] = Field(
        "auto",
        description="compute dtype of the encoder during BR training: bfloat16 (CPU autocast), float32, or auto "
        "(bfloat16 where the CPU has native bfloat16 matmuls, else float32)",
    )
    lr: float = Field(1e-3, gt=0.0, le=1.0)
    weight_decay: float = Field(1e-4, ge=0.0, le=1.0)
    base_version: str | None = Field(None, description="start from this version; default: the promoted")
    net_config: dict[str, Any] | None = Field(
        None,
        description="start from a random init of a preset with these fields (key 'preset': 'cpu' "
        "(default) | 'paper' | 'tiny'); excludes base_version",
    )

    @model_validator(mode="after")
    def _one_start(self) -> JobRequest:
        if self.base_version is not None and self.net_config is not None:
            raise fields_error(("base_version", "net_config"), "give at most one of base_version or net_config")
        return self


class RandomInitRequest(StrictModel):
    """A random init of a preset as a version of the store, so a run from scratch explores its first
    loop with the very network its first training job starts from (same config, same seed)."""

    net_config: dict[str, Any] = Field(
        default_factory=lambda: {"preset": "cpu"},
        description="key 'preset' ('cpu' (default) | 'paper' | 'tiny') and NetConfig fields to override",
    )
    seed: int = Field(
        0,
        ge=0,
        le=SEED_MAX,
        description="torch seed of the init; a job from this net_config and seed makes the same weights",
    )


class EpochProgress(BaseModel):
    stage: str
    epoch: int
    epochs: int
    loss: float
    heldout_precision: float
    heldout_recall: float


class JobStatus(BaseModel):
    job_id: str
    owner: str
    status: JobState
    message: str | None = None
    request: JobRequest
    created_at: float
    started_at: float | None = None
    finished_at: float | None = None
    stop_requested: bool = False
    progress: EpochProgress | None = Field(None, description="the last finished epoch")
    history: list[EpochProgress] = Field(default_factory=list, description="every finished epoch")
    result_version: str | None = Field(None, description="the model version the job wrote")
    version: str | None = Field(None, description="the same as result_version: what to promote on SUCCEEDED")
    replay_upto: str | None = Field(None, description="newest replay entry id the job trained on (SUCCEEDED)")
    replay_records: int | None = Field(None, description="replay records the job trained on: all up to replay_upto")
    replay_acknowledged: int | None = Field(
        None, description="consumer-group entries it acknowledged (new ones, and any an earlier job left)"
    )


class JobPage(BaseModel):
    items: list[JobStatus]
    next_page_token: str | None = None


class JobLogs(BaseModel):
    job_id: str
    logs: str


class CalibrationMap(StrictModel):
    method: Literal["identity", "temperature", "platt", "beta"]
    params: list[float] = Field(
        default_factory=list, max_length=3, description="temperature: [T]; platt: [a, b]; beta: [a, b, c], a, b >= 0"
    )


class CalibrationSet(StrictModel):
    """A version's calibration (services/common/calibration.py), fitted on training-split scenes only."""

    prior: CalibrationMap
    posterior: CalibrationMap
    fitted_on: list[str] = Field(description="the scene ids the maps were fitted on (all of the training split)")
    report: dict[str, Any] = Field(default_factory=dict, description="held-out figures of each candidate map")


class ValidationFigures(StrictModel):
    """How a version plays the training split's held-out scenes: mean F1 by picking rule, and the rule
    robot sessions use for it by default (the better one)."""

    scenes: list[str] = Field(description="training-split scene ids")
    budget_fraction: float = Field(gt=0.0, le=1.0)
    f1: dict[Literal["uncertainty", "information_gain"], float]
    rule: Literal["uncertainty", "information_gain"]


class CardUpdate(StrictModel):
    """Fields set on a version's card (admin): its calibration, its validation figures."""

    calibration: CalibrationSet | None = None
    validation: ValidationFigures | None = None


class ModelCard(BaseModel):
    """What a user needs to trust a version: how it was trained, on which data, with what result."""

    training_command: str | None = Field(None, description="the command (or job request) that trained it")
    data_version: str | None = Field(None, description="benchmark version and seed of the training scenes")
    code_version: str | None = Field(None, description="git commit of the code that trained it")
    heldout: dict[str, float] = Field(default_factory=dict, description="held-out scores (F1, MCC, ...)")
    replay: dict[str, Any] | None = Field(None, description="stream, newest entry id and records trained on")
    weights_dtype: str | None = Field(None, description="dtype of the stored weights (float16 for shipped ones)")
    br_precision: str | None = Field(
        None, description="float32 or bfloat16: what BR trained in (a job's precision `auto`, resolved where it ran)"
    )
    calibration: CalibrationSet | None = Field(
        None,
        description="the maps applied to its R^s and posteriors, and the training-split scenes they were fitted on",
    )
    validation: ValidationFigures | None = Field(
        None, description="training-split validation figures: F1 by picking rule, the rule sessions default to"
    )
    notes: str | None = None


class ModelVersion(BaseModel):
    version: str
    trained: bool
    created_at: float
    promoted: bool
    parent: str | None = Field(None, description="the version training started from")
    job_id: str | None = None
    config: dict[str, Any] = Field(description="the NetConfig of the version")
    metrics: dict[str, float] = Field(default_factory=dict, description="last held-out figures")
    card: ModelCard | None = Field(None, description="how the version was made; None for a random init")


class ModelPage(BaseModel):
    items: list[ModelVersion]
    next_page_token: str | None = None
    promoted: str | None
    serving: str | None = Field(description="the version this replica is answering with by default")
    routes: dict[str, str] = Field(default_factory=dict, description="room type -> the specialist answering it")


class PromotionRequest(StrictModel):
    room_type: RoomType | None = Field(default=None, description="serve it for this room type only (a specialist)")
    why: str = Field(default="", max_length=500, description="kept in the promotion log")


class RollbackRequest(StrictModel):
    room_type: RoomType | None = Field(default=None, description="the room type's specialist (default: the default)")
    why: str = Field(default="", max_length=500)


class PromotionRecord(BaseModel):
    """One change of what is served, from the promotion log."""

    at: float
    version: str
    room_type: str | None
    previous: str | None
    by: str = Field(description="the token subject that promoted")
    why: str
    rollback: bool


class PromotionLog(BaseModel):
    items: list[PromotionRecord] = Field(description="newest first")
