"""What a policy server remembers of its episodes (in process, the newest ``capacity`` of them)."""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from services.common.clients.episode import Observed
from services.common.schemas.models import InlineScene
from services.common.schemas.policy import PolicyObservation


@dataclass
class EpisodeMemory:
    num_objects: int
    scene: InlineScene | None
    observed: Observed = field(default_factory=dict)
    failed: set[int] = field(default_factory=set)  # objects the evaluator refused (never ask again)


class Episodes:
    def __init__(self, capacity: int = 32) -> None:  # a scene is ~1 MB of clouds
        self.capacity = capacity
        self._items: OrderedDict[str, EpisodeMemory] = OrderedDict()

    def update(self, observation: PolicyObservation) -> EpisodeMemory:
        """The episode's memory after this observation (a new one at step 0)."""
        memory = self._items.get(observation.episode_id)
        if memory is None or observation.scene is not None:
            memory = EpisodeMemory(observation.num_objects, observation.scene)
            self._items[observation.episode_id] = memory
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)
        if observation.revealed is not None:
            memory.observed[observation.revealed.object_id] = list(observation.revealed.changed)
        return memory

    def pop(self, episode_id: str) -> EpisodeMemory | None:
        return self._items.pop(episode_id, None)


def observed_edges(observed: Observed) -> list[list[int]]:
    return [[i, j] for i, changed in sorted(observed.items()) for j in changed]


def graph_edges(graph: np.ndarray) -> list[list[int]]:
    return [[int(i), int(j)] for i, j in np.argwhere(graph)]
