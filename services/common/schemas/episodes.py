"""Episodes on the wire: creating one, acting on an object, and its history.

Interaction results speak AI2-THOR's vocabulary (``lastActionSuccess``, ``errorMessage``, state names
such as ``isToggled``/``isOpen``); they carry the revealed row i only (which objects changed), never
anything of the ground truth beyond it.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field, model_validator

from services.common.budget import interaction_budget
from services.common.replay import ReplayTags
from services.common.schemas.scenes import SceneId
from services.common.schemas.strict import StrictModel, fields_error

EpisodeStatus = Literal["open", "closed"]


class EpisodeCreate(StrictModel):
    """Give at most one of ``budget`` (a count) or ``budget_fraction`` (of the scene's objects); with
    neither, the system's default of 10% of the objects (``budget.DEFAULT_BUDGET_FRACTION``).

    The budget rule is ``services.common.budget.interaction_budget``: a count is capped at the number
    of objects; a fraction rounds down with a floor of one, ``max(1, floor(fraction * N))``.
    """

    scene_id: SceneId
    budget: int | None = Field(default=None, ge=0, description="interactions allowed (capped at N)")
    budget_fraction: float | None = Field(
        default=None, gt=0.0, le=1.0, allow_inf_nan=False, description="fraction of the scene's objects"
    )
    replay_stream: str | None = Field(
        default=None,
        pattern=r"^[a-z0-9][a-z0-9._-]{0,63}$",
        description="evaluator scope: append each new interaction to Redis stream ifr:replay:{<name>}",
    )
    owner: str | None = Field(
        default=None,
        min_length=1,
        max_length=128,
        description="evaluator scope: open the episode on behalf of this subject (the evaluator service opens a "
        "client-driven submission's episodes for its participant, with the phase's budget)",
    )
    replay_tags: ReplayTags | None = Field(
        default=None, description="with replay_stream: who makes the interactions, copied into each replay record"
    )

    @model_validator(mode="after")
    def _one_budget(self) -> EpisodeCreate:
        if self.budget is not None and self.budget_fraction is not None:
            raise fields_error(("budget", "budget_fraction"), "give at most one of budget (a count) or budget_fraction")
        if self.replay_tags is not None and self.replay_stream is None:
            raise fields_error(("replay_tags", "replay_stream"), "replay_tags go with a replay_stream")
        return self

    def resolve_budget(self, num_objects: int) -> int:
        return interaction_budget(num_objects, count=self.budget, fraction=self.budget_fraction)


class Episode(BaseModel):
    episode_id: str = Field(description="a UUID")
    scene_id: str
    owner: str = Field(description="subject of the token that created it")
    num_objects: int
    budget: int = Field(description="interactions allowed in total")
    budget_left: int
    status: EpisodeStatus
    replay_stream: str | None = None
    created_at: float = Field(description="unix time, seconds")
    idle_ttl_s: int = Field(description="the episode expires after this many seconds without use")


class StateChange(BaseModel):
    object_id: int
    states: dict[str, bool] = Field(description="the responder's new states, AI2-THOR names")


class InteractionRequest(StrictModel):
    object_id: int = Field(ge=0, description="id of the object to act on (< num_objects)")


class InteractionResult(BaseModel):
    """The row revealed by acting on ``object_id``: ``changed`` lists every object whose state changed
    (``e_ij = 1``), sorted by id. A repeat returns the first observation again, spending nothing."""

    episode_id: str
    object_id: int
    step: int = Field(description="0-based position of the first interaction on this object")
    changed: list[StateChange]
    repeated: bool
    budget_left: int
    truncated: bool = Field(description="true once the budget is spent")
    lastActionSuccess: bool = True  # noqa: N815 - AI2-THOR's name
    errorMessage: str = ""  # noqa: N815 - AI2-THOR's name


class EpisodeHistory(Episode):
    interactions: list[InteractionResult] = Field(description="first interaction on each object, in order")
