"""Scenes on the wire: what a listing shows, what an agent may see, and the evaluator-only ground truth.

``SceneView`` must never grow a category, a state or a relation: those are ``GroundTruth``, served
only with an evaluator or admin token (api-conventions: ground truth is never reachable by a policy).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field, StringConstraints

from services.common.codec import Array

SCENE_ID_PATTERN = r"^[a-z0-9_]+(?:-[a-z0-9_]+){0,7}$"
"""What a scene id may look like (``kitchen-train-0007``, ``bedroom-ood-0003-s1``): lowercase words
joined by hyphens. No slash, dot, query or control character can reach a URL that embeds one."""

SceneId = Annotated[str, StringConstraints(pattern=SCENE_ID_PATTERN, min_length=1, max_length=128)]

RoomType = Literal["kitchen", "bathroom", "bedroom", "living_room"]
Split = Literal["train", "test", "ood"]


class SceneSummary(BaseModel):
    scene_id: str = Field(examples=["kitchen-train-0007"])
    room_type: str
    split: str
    num_objects: int = Field(ge=1)


class ScenePage(BaseModel):
    items: list[SceneSummary]
    next_page_token: str | None = Field(
        default=None, description="pass as page_token for the next page; null on the last page"
    )


class SceneView(BaseModel):
    """What the paper's agent sees of a scene (docs/reference.md, Task and observations): per object
    an id, a unit point cloud, a centre and a scale. Object ``i`` of the arrays has id ``object_ids[i]`` (== i)."""

    scene_id: str
    room_type: str
    split: str
    num_objects: int = Field(ge=1)
    object_ids: list[int]
    points: Array = Field(description="FP32 [N, 2048, 3]: zero-centred point clouds, bounding-box diagonal 1")
    centres: Array = Field(description="FP32 [N, 3]: object centres in the room frame, metres, z up")
    scales: Array = Field(description="FP32 [N]: isotropic scale (bounding-box diagonal), metres")


class ObjectTruth(BaseModel):
    id: int
    category: str = Field(examples=["LightSwitch"])
    variant: str
    initial_state: dict[str, bool] = Field(description="AI2-THOR state names, e.g. isToggled, isOpen")
    variant_seen: bool = Field(True, description="whether this geometry variant occurs in training scenes")


RelationKind = Literal["one_to_one", "many_to_many"]
"""How a relation type binds its instances, as the benchmark grammar says (RelationTruth.kind)."""


class RelationTruth(BaseModel):
    trigger: int
    responder: int
    type: str = Field(examples=["LightSwitch->CeilingLamp"])
    kind: RelationKind = Field(
        examples=["one_to_one"],
        description="the kind of relation type `type` in the benchmark's grammar: one_to_one (the layout binds "
        "each trigger instance to one responder; self relations too) or many_to_many (every trigger "
        "instance of the scene acts on every responder instance, some only where the trigger holds it)",
    )


class GroundTruth(BaseModel):
    """Evaluator/admin only: categories, initial states and the relation graph of a scene."""

    scene_id: str
    num_objects: int
    objects: list[ObjectTruth]
    relations: list[RelationTruth]
    adjacency: Array = Field(description="BOOL [N, N]: adjacency[i, j] when acting on i changes j")
