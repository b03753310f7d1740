"""The exploration reward of the paper (docs/reference.md, Reward), defined once for the orchestrator's
PPO rollouts, the replay records and the Gymnasium env: ``2 * max_j |r_ij - e_ij| + 1[any_j e_ij] - 1``
on the belief BEFORE row i is revealed. Repeats and stops are not interactions: they give 0."""

from __future__ import annotations

import numpy as np

ALPHA, BETA, GAMMA = 2.0, 1.0, 1.0  # the paper's weights: surprise, any change, cost of a touch


def exploration_reward(belief_row: np.ndarray, revealed_row: np.ndarray) -> float:
    """``alpha * max_j |r_ij - e_ij| + beta * 1[any_j e_ij] - gamma`` for one revealed row.

    belief_row: float [N], r_i. before the interaction; revealed_row: bool/0-1 [N], e_i."""
    revealed = np.asarray(revealed_row, dtype=np.float64)
    surprise = float(np.max(np.abs(np.asarray(belief_row, dtype=np.float64) - revealed))) if revealed.size else 0.0
    return ALPHA * surprise + BETA * float(revealed.any()) - GAMMA
