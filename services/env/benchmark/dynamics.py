"""What an interaction reveals: acting on object i changes the states of its responders.

A pure function of (scene, i): every effect comes from the scene's grammar row and is applied to
the responder's INITIAL state, so the observation never depends on what was touched before.
"""

from __future__ import annotations

from services.env.benchmark.grammar import by_name
from services.env.benchmark.scene import Scene


def observe(scene: Scene, i: int) -> dict[int, dict[str, bool]]:
    """Acting on object i: {responder id: its new states}. The keys are exactly row i of
    scene.adjacency(); each value is the responder's initial states with the effects applied."""
    if not 0 <= i < scene.num_objects:
        raise IndexError(f"object {i} not in scene {scene.scene_id} ({scene.num_objects} objects)")
    table = by_name()
    changed: dict[int, dict[str, bool]] = {}
    for rel in scene.relations:
        if rel.trigger != i:
            continue
        effect = table[rel.type].effect
        states = changed.setdefault(rel.responder, dict(scene.objects[rel.responder].initial_state))
        initial = scene.objects[rel.responder].initial_state[effect.state]
        states[effect.state] = effect.apply(initial)
    return changed
