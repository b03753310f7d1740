"""The nouns of the benchmark: a scene, its objects and its ground-truth relations.

These types are the contract other services code against; they hold data only. Everything that
makes a scene (layout, grammar, geometry) lives elsewhere and never mutates a Scene after creation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

RoomType = Literal["kitchen", "bathroom", "bedroom", "living_room"]
Split = Literal["train", "test", "ood"]

ROOM_TYPES: tuple[RoomType, ...] = ("kitchen", "bathroom", "bedroom", "living_room")
SPLITS: tuple[Split, ...] = ("train", "test", "ood")


def _empty_f32(*shape: int) -> np.ndarray:
    return np.zeros(shape, dtype=np.float32)


@dataclass(frozen=True)
class SceneObject:
    """One object. ``mount`` says what holds it up and ``support`` which object (-1: none/shell)."""

    id: int  # 0..N-1, index into the scene's arrays
    category: str  # AI2-THOR-style name, e.g. "LightSwitch"
    variant: str  # geometry variant id, e.g. "LightSwitch/07"
    initial_state: dict[str, bool]  # only the states this category has
    mount: str = "floor"  # "floor" | "cover" (rugs) | "surface" | "wall" | "ceiling" | "part" | "held" | "shell"
    support: int = -1  # id of the object it rests on, is part of or is held by; -1 for floor/wall/ceiling/shell
    # ground truth for evaluation only (seen / unseen breakdowns), never shown to a participant:
    # whether this variant's geometry occurs in training scenes
    variant_seen: bool = True


@dataclass(frozen=True)
class Relation:
    """Acting on ``trigger`` changes the state of ``responder`` as grammar row ``type`` says."""

    trigger: int
    responder: int  # == trigger for self relations
    type: str  # name of the grammar row, e.g. "LightSwitch->CeilingLamp"


@dataclass(frozen=True)
class Scene:
    """A room: objects as unit point clouds with centres and scales, plus the relation graph.

    ``points[i] * scales[i] + centres[i]`` gives object i's surface in the room frame (metres, z up).
    ``extents`` are the axis-aligned box sizes in metres (room frame) used by the layout.
    """

    scene_id: str  # f"{room_type}-{split}-{index:04d}" (seed 0); other seeds: f"...-s{seed}"
    room_type: str
    split: str
    index: int
    seed: int
    objects: tuple[SceneObject, ...]
    points: np.ndarray  # float32 [N, 2048, 3], room axes, zero-centred, bounding-box diagonal 1, one sample each
    centres: np.ndarray  # float32 [N, 3], metres, room frame (z up)
    scales: np.ndarray  # float32 [N], bounding-box diagonal in metres
    relations: tuple[Relation, ...]
    extents: np.ndarray = field(default_factory=lambda: _empty_f32(0, 3))  # float32 [N, 3], metres
    room_size: tuple[float, float, float] = (0.0, 0.0, 0.0)  # width (x), depth (y), height (z)
    style: str = "default"  # "default" | "ood"

    @property
    def num_objects(self) -> int:
        return len(self.objects)

    def adjacency(self) -> np.ndarray:
        """bool [N, N]: adj[i, j] is True when acting on i changes the state of j."""
        adj = np.zeros((self.num_objects, self.num_objects), dtype=bool)
        for rel in self.relations:
            adj[rel.trigger, rel.responder] = True
        return adj

    def interactive_ids(self) -> list[int]:
        """Objects taking part in any relation (as trigger or responder), sorted."""
        ids = {r.trigger for r in self.relations} | {r.responder for r in self.relations}
        return sorted(ids)


def scene_id_for(room_type: str, split: str, index: int, seed: int = 0) -> str:
    base = f"{room_type}-{split}-{index:04d}"
    return base if seed == 0 else f"{base}-s{seed}"
