"""Turn a composed layout into a Scene: shuffled ids, initial states, per-instance point clouds.

Ids are shuffled so that the order of objects says nothing about which control drives what. Every
object samples its own cloud (seeded by scene and object id), in room axes at its own angle.
"""

from __future__ import annotations

import numpy as np

from services.env.benchmark.categories import by_name, variant_seen_in_training
from services.env.benchmark.compose import compose
from services.env.benchmark.layout import Item
from services.env.benchmark.pointcloud import instance_points, stable_seed
from services.env.benchmark.relations import instantiate
from services.env.benchmark.scene import Relation, Scene, SceneObject, scene_id_for


def initial_state(category: str, rng: np.random.Generator) -> dict[str, bool]:
    """States a flip acts on start at random; states a set-effect acts on start where it changes them."""
    return {
        name: bool(rng.random() < 0.5) if needed is None else bool(needed)
        for name, needed in by_name()[category].states
    }


def generate_scene(room_type: str, split: str, index: int, seed: int) -> Scene:
    """The scene of (room_type, split, index, seed), deterministic."""
    lay, _ = compose(room_type, split, index, seed)
    items = lay.items
    rng = np.random.default_rng(stable_seed("ids", room_type, split, index, seed))
    order = rng.permutation(len(items))  # new id k holds old item order[k]
    new_id = {int(old): k for k, old in enumerate(order)}
    objects, cats = [], []
    for k, old in enumerate(order):
        it: Item = items[int(old)]
        support = new_id[it.support] if it.support >= 0 else -1
        state = initial_state(it.category, rng)
        seen = variant_seen_in_training(it.variant)
        objects.append(SceneObject(k, it.category, it.variant, state, it.mount, support, seen))
        cats.append(it.category)
    bindings = [(new_id[t], new_id[r]) for t, r in lay.bindings]
    contacts = [(new_id[t], new_id[r]) for t, r in lay.contacts]
    relations = tuple(Relation(t, r, name) for t, r, name in instantiate(cats, bindings, contacts))
    ordered = [items[int(old)] for old in order]
    points = [
        instance_points(it.variant, it.angle, stable_seed("points", room_type, split, index, seed, k))
        for k, it in enumerate(ordered)
    ]
    extents = np.stack([it.ext for it in ordered])
    return Scene(
        scene_id=scene_id_for(room_type, split, index, seed),
        room_type=room_type,
        split=split,
        index=index,
        seed=seed,
        objects=tuple(objects),
        points=np.stack(points).astype(np.float32),
        centres=np.stack([it.centre for it in ordered]).astype(np.float32),
        scales=np.linalg.norm(extents, axis=1).astype(np.float32),
        relations=relations,
        extents=extents.astype(np.float32),
        room_size=(lay.room.width, lay.room.depth, lay.room.height),
        style="ood" if split == "ood" else "default",
    )
