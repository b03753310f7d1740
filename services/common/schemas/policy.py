"""The policy-server protocol: what the evaluator sends a submitted policy and what it must answer.
Shared by the evaluator service (services/evaluator/) and the shipped policy servers
(services/policies/), so both sides validate the same models.

A policy server has two routes (``services.common.policy_server.protocol_app`` builds one):
- ``POST /v1/act``: a ``PolicyObservation`` (the scene's objects at step 0, then each revealed row)
  -> a ``PolicyAction`` (act on an object, or stop);
- ``POST /v1/predict``: an ``EpisodeEnd`` -> a ``PolicyPrediction`` (the predicted relation graph).

What it receives is what the paper's agent may see: per object a unit point cloud, a centre and a
scale, the budget, and for each object acted on the ids of the objects whose state changed (row i of
the interaction matrix). Never a scene id, a category, a state, a relation or an env episode id.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field, model_validator

from services.common.schemas.models import InlineScene
from services.common.schemas.strict import StrictModel, fields_error

EndReason = Literal["stopped", "budget_spent", "all_touched"]
Edge = Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=2, max_length=2)]


class RevealedRow(StrictModel):
    object_id: int = Field(ge=0, description="the object acted on")
    changed: list[int] = Field(description="ids of the objects whose state changed (e_ij = 1), sorted")


class PolicyObservation(StrictModel):
    """Step 0 carries ``scene`` (and no ``revealed``); every later step the row the last action revealed."""

    episode_id: str = Field(description="opaque id of this evaluation episode (not the env's)")
    step: int = Field(ge=0, description="actions taken so far, failed ones included")
    num_objects: int = Field(ge=1)
    budget: int = Field(ge=0, description="actions allowed in this episode")
    budget_left: int = Field(ge=0)
    scene: InlineScene | None = Field(default=None, description="the objects, at step 0 only")
    revealed: RevealedRow | None = Field(default=None, description="what the last action revealed (null: it failed)")
    last_error: str | None = Field(default=None, description="why the previous answer was refused (a failed step)")


class PolicyAction(StrictModel):
    action: Literal["act", "stop"]
    object_id: int | None = Field(default=None, ge=0, description="for 'act': the object, 0 <= id < num_objects")

    @model_validator(mode="after")
    def _object_with_act(self) -> PolicyAction:
        if (self.action == "act") != (self.object_id is not None):
            raise fields_error(("action", "object_id"), "'act' needs an object_id; 'stop' takes none")
        return self


class EpisodeEnd(StrictModel):
    episode_id: str
    reason: EndReason
    interactions: int = Field(ge=0, description="objects acted on")


class PolicyPrediction(StrictModel):
    edges: list[Edge] = Field(
        description="the predicted relation graph as [trigger, responder] pairs (acting on trigger changes "
        "responder; [i, i] for a self relation), ids < num_objects"
    )


class PolicyInfo(BaseModel):
    """``GET /v1/info`` of a shipped policy server (optional for others)."""

    name: str
    description: str
