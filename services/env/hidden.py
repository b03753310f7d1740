"""The hidden test phase's scenes, as the env service serves them: the benchmark's test split (held-out
geometry) generated from the server-only seed, under opaque ids (``services.common.hidden_scenes``).

They are never listed; their ground truth is served, like every scene's, to evaluators and admins
only; participants reach them only through the episodes the evaluator service opens for a submission."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from services.common.hidden_scenes import hidden_scene_id
from services.env.benchmark.scene import ROOM_TYPES, Scene, scene_id_for
from services.env.benchmark.store import SPLIT_SIZES, BenchmarkStore


class HiddenScenes:
    def __init__(self, data_dir: Path, seed: int) -> None:
        self._store = BenchmarkStore(data_dir, seed)
        self._seed = seed
        self._index = {
            hidden_scene_id(seed, room_type, index): (room_type, index)
            for room_type in ROOM_TYPES
            for index in range(SPLIT_SIZES["test"])
        }

    def owns(self, scene_id: str) -> bool:
        return scene_id in self._index

    def load(self, scene_id: str) -> Scene:
        """The scene under its opaque id (the seed and index it was built from stay here); built on first
        use. KeyError for an id that is not one of them."""
        room_type, index = self._index[scene_id]
        scene = self._store.load(scene_id_for(room_type, "test", index, self._seed))
        return dataclasses.replace(scene, scene_id=scene_id, seed=0, index=0)
