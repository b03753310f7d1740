"""Tiny synthetic scenes shared by the model tests: geometry decides who triggers whom."""

from __future__ import annotations

import numpy as np

from services.model.datasets import Trajectory
from tests.nets._nets_data import cloud


def trajectory(key: str, n_objects: int, n_points: int, seed: int) -> Trajectory:
    """Discs (1) trigger spheres (0); rods are background. Every disc and a few others are acted on."""
    rng = np.random.default_rng(seed)
    kinds = rng.integers(0, 3, n_objects)
    kinds[:2] = [1, 0]
    truth = (kinds[:, None] == 1) & (kinds[None, :] == 0)
    acted = [int(i) for i in np.flatnonzero(kinds == 1)] + [int(i) for i in np.flatnonzero(kinds != 1)[:2]]
    return Trajectory(
        scene_key=key,
        points=np.stack([cloud(int(k), n_points, rng) for k in kinds]),
        centres=rng.uniform(0, 3, (n_objects, 3)).astype(np.float32),
        scales=rng.uniform(0.2, 1.0, n_objects).astype(np.float32),
        steps=[(i, truth[i]) for i in acted],
    )
