"""Turn a composed layout into a Scene: shuffled ids, initial states, turned unit point clouds.

Ids are shuffled so that the order of objects says nothing about which control drives what.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from services.env.benchmark.categories import by_name
from services.env.benchmark.compose import compose
from services.env.benchmark.layout import Item
from services.env.benchmark.pointcloud import stable_seed
from services.env.benchmark.relations import instantiate
from services.env.benchmark.scene import Relation, Scene, SceneObject, scene_id_for


def turn_points(points: np.ndarray, quarter_turns: int) -> np.ndarray:
    """Turn [..., 3] points by quarter turns about z (exact: axis swaps and sign flips)."""
    out = points.copy()
    for _ in range(quarter_turns % 4):
        out = np.stack([-out[..., 1], out[..., 0], out[..., 2]], axis=-1)
    return out


def initial_state(category: str, rng: np.random.Generator) -> dict[str, bool]:
    """States a flip acts on start at random; states a set-effect acts on start where it changes them."""
    return {
        name: bool(rng.random() < 0.5) if needed is None else bool(needed)
        for name, needed in by_name()[category].states
    }


PointsFn = Callable[[str], np.ndarray]


def generate_scene(room_type: str, split: str, index: int, seed: int, points: PointsFn) -> Scene:
    """The scene, with each variant's unit cloud from `points` (the store's per-variant cache)."""
    lay, _ = compose(room_type, split, index, seed)
    items = lay.items
    rng = np.random.default_rng(stable_seed("ids", room_type, split, index, seed))
    order = rng.permutation(len(items))  # new id k holds old item order[k]
    new_id = {int(old): k for k, old in enumerate(order)}
    objects, cats = [], []
    for k, old in enumerate(order):
        it: Item = items[int(old)]
        support = new_id[it.support] if it.support >= 0 else -1
        objects.append(SceneObject(k, it.category, it.variant, initial_state(it.category, rng), it.mount, support))
        cats.append(it.category)
    bindings = [(new_id[t], new_id[r]) for t, r in lay.bindings]
    relations = tuple(Relation(t, r, name) for t, r, name in instantiate(cats, bindings))
    ordered = [items[int(old)] for old in order]
    return Scene(
        scene_id=scene_id_for(room_type, split, index, seed),
        room_type=room_type,
        split=split,
        index=index,
        seed=seed,
        objects=tuple(objects),
        points=np.stack([turn_points(points(it.variant), it.turns) for it in ordered]).astype(np.float32),
        centres=np.stack([it.centre for it in ordered]).astype(np.float32),
        scales=np.array([it.geom.scale * it.jitter for it in ordered], dtype=np.float32),
        relations=relations,
        extents=np.stack([it.ext for it in ordered]).astype(np.float32),
        room_size=(lay.room.width, lay.room.depth, lay.room.height),
        style="ood" if split == "ood" else "default",
    )
