import numpy as np
import pytest

from services.common.scoring import score_graph


def test_scores_count_every_entry() -> None:
    truth = np.zeros((3, 3), bool)
    truth[0, 1] = truth[2, 2] = True
    pred = np.zeros((3, 3), bool)
    pred[0, 1] = pred[1, 0] = True
    s = score_graph(pred, truth)
    assert (s.precision, s.recall, s.f1) == (0.5, 0.5, 0.5)
    # tp=1 fp=1 fn=1 tn=6: (6 - 1) / sqrt(2 * 2 * 7 * 7)
    assert s.mcc == pytest.approx(5 / 14)


def test_perfect_and_empty_predictions() -> None:
    truth = np.eye(4, dtype=bool)
    assert score_graph(truth, truth).f1 == 1.0 and score_graph(truth, truth).mcc == 1.0
    empty = score_graph(np.zeros((4, 4), bool), truth)
    assert (empty.precision, empty.recall, empty.f1, empty.mcc) == (0.0, 0.0, 0.0, 0.0)


def test_shapes_must_agree() -> None:
    with pytest.raises(ValueError):
        score_graph(np.zeros((2, 2), bool), np.zeros((3, 3), bool))
