"""The two reference oracles, recomputed from ground truth: by hand on a tiny room, and on a small
sample of test scenes against the benchmark's targets (category oracle well below the 20% oracle)."""

from __future__ import annotations

import numpy as np
import pytest

from services.common.scoring import score_graph
from services.env.benchmark.oracles import (
    category_prediction,
    interaction_prediction,
    oracle_f1,
    truth_matrix,
)
from services.env.benchmark.scene import ROOM_TYPES
from services.env.benchmark.stats import SceneFigures, layout_figures

# two switches by the door, two ceiling lamps, a faucet (self row)
ROOM = ("LightSwitch", "LightSwitch", "CeilingLamp", "CeilingLamp", "Faucet", "Chair")
TRUTH = ((0, 3, "LightSwitch->CeilingLamp"), (1, 2, "LightSwitch->CeilingLamp"), (4, 4, "Faucet->Faucet"))


def test_category_oracle_predicts_every_pair_the_grammar_allows() -> None:
    pred = category_prediction(ROOM)
    expected = np.zeros((6, 6), bool)
    expected[[0, 0, 1, 1], [2, 3, 2, 3]] = True
    expected[4, 4] = True
    assert (pred == expected).all()
    s = score_graph(pred, truth_matrix(6, TRUTH))
    assert s.recall == 1.0 and s.precision == pytest.approx(3 / 5)


def test_interaction_oracle_observes_the_most_ambiguous_rows() -> None:
    truth = truth_matrix(6, TRUTH)
    pred = interaction_prediction(ROOM, truth, fraction=0.2)  # budget 1 of 6: switch 0 (ties: lowest id)
    assert (pred[0] == truth[0]).all() and pred[1, 2] and pred[1, 3]
    assert oracle_f1(ROOM, TRUTH) == pytest.approx((2 * 0.6 / 1.6, 2 * 0.75 / 1.75))
    assert (interaction_prediction(ROOM, truth, fraction=1.0) == truth).all()


@pytest.fixture(scope="module")
def test_sample() -> dict[str, list[SceneFigures]]:
    return {rt: [layout_figures(rt, "test", i) for i in range(20)] for rt in ROOM_TYPES}


def test_on_test_scenes_interaction_closes_what_categories_leave_open(
    test_sample: dict[str, list[SceneFigures]],
) -> None:
    for room_type, scenes in test_sample.items():
        f1 = np.array([oracle_f1(s.categories, s.relations) for s in scenes])
        category, interaction = f1.mean(axis=0)
        assert category <= 0.88, (room_type, category)  # full test split: <= 0.85 (ifr data stats)
        assert interaction >= 0.95, (room_type, interaction)
        assert (f1[:, 1] >= f1[:, 0]).all()  # observing rows never hurts
