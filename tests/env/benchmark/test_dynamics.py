"""Observations: the row of the adjacency, effects from the grammar, relative to initial states."""

from __future__ import annotations

import numpy as np

from services.env.benchmark.dynamics import observe
from services.env.benchmark.grammar import by_name
from services.env.benchmark.scene import Scene


def test_observation_keys_are_the_adjacency_row(scenes: list[Scene]) -> None:
    for scene in scenes:
        adj = scene.adjacency()
        for i in range(scene.num_objects):
            assert set(observe(scene, i)) == set(np.flatnonzero(adj[i]).tolist())


def test_every_observed_change_comes_from_the_grammar(scenes: list[Scene]) -> None:
    table = by_name()
    for scene in scenes:
        for rel in scene.relations:
            new = observe(scene, rel.trigger)[rel.responder]
            initial = scene.objects[rel.responder].initial_state
            effect = table[rel.type].effect
            assert new[effect.state] == effect.apply(initial[effect.state])
            assert new[effect.state] != initial[effect.state], "an effect must be visible"
            changed = {k for k in new if new[k] != initial[k]}
            allowed = {
                table[r.type].effect.state
                for r in scene.relations
                if r.trigger == rel.trigger and r.responder == rel.responder
            }
            assert changed <= allowed


def test_observation_is_pure(scenes: list[Scene]) -> None:
    scene = scenes[0]
    first = [observe(scene, i) for i in range(scene.num_objects)]
    for i in reversed(range(scene.num_objects)):  # touching in another order changes nothing
        assert observe(scene, i) == first[i]
