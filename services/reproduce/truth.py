"""A test scene's ground truth as the evaluation reads it (evaluator token only): the adjacency, the
kind of each true relation, the objects' categories and whether their geometry variant was seen in
training. Built once per scene from the env service's ``GroundTruth``; never shown to a picker.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.common.schemas.scenes import GroundTruth

GEOMETRY_GROUPS = ("seen", "unseen", "unknown")


@dataclass(frozen=True)
class SceneTruth:
    scene_id: str
    adjacency: np.ndarray  # bool [N, N]
    kinds: dict[tuple[int, int], str]  # (trigger, responder) -> "one_to_one" | "many_to_many"
    categories: list[str]
    variant_seen: list[bool | None]  # None: the benchmark does not say

    @property
    def num_objects(self) -> int:
        return int(self.adjacency.shape[0])

    def geometry_masks(self) -> dict[str, np.ndarray]:
        """Entry (i, j) is "unseen" when either object's variant is unseen in training, "seen" when
        both are seen, else "unknown" (benchmarks that do not say)."""
        seen = np.array([s is True for s in self.variant_seen])
        unseen = np.array([s is False for s in self.variant_seen])
        any_unseen = unseen[:, None] | unseen[None, :]
        both_seen = seen[:, None] & seen[None, :]
        return {"seen": both_seen, "unseen": any_unseen, "unknown": ~(both_seen | any_unseen)}


def scene_truth(truth: GroundTruth) -> SceneTruth:
    adjacency = np.asarray(truth.adjacency, dtype=bool)
    kinds: dict[tuple[int, int], str] = {(r.trigger, r.responder): r.kind for r in truth.relations}
    seen: list[bool | None] = []
    for obj in truth.objects:
        value = getattr(obj, "variant_seen", None)
        if value is None and obj.model_extra:
            value = obj.model_extra.get("variant_seen")
        seen.append(None if value is None else bool(value))
    return SceneTruth(truth.scene_id, adjacency, kinds, [o.category for o in truth.objects], seen)
