"""The paper's exploration reward on a three-object scene, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from services.common.reward import exploration_reward


def test_reward_on_a_three_object_scene() -> None:
    # belief before acting on object 0 (a switch that drives object 2): row 0 of the 3 x 3 belief
    belief = np.array([[0.1, 0.2, 0.3], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    revealed = np.array([False, False, True])
    # 2 * max(|0.1-0|, |0.2-0|, |0.3-1|) + 1 (something changed) - 1 = 1.4
    assert exploration_reward(belief[0], revealed) == pytest.approx(1.4)
    # a background object whose row the belief already had right: 2 * 0.0 + 0 - 1 = -1
    assert exploration_reward(belief[1], np.zeros(3, bool)) == pytest.approx(-1.0)
    # a confident wrong belief about a nothing-changes row: 2 * 0.9 + 0 - 1 = 0.8
    assert exploration_reward(np.array([0.9, 0.0, 0.0]), np.zeros(3, bool)) == pytest.approx(0.8)
