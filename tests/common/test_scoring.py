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


@pytest.mark.parametrize(
    "truth",
    [np.zeros((3, 3), bool), np.ones((3, 3), bool), np.eye(3, dtype=bool), np.zeros((1, 1), bool)],
    ids=["empty", "full", "diagonal", "one-object"],
)
def test_a_perfect_prediction_scores_one_on_every_metric(truth: np.ndarray) -> None:
    s = score_graph(truth.copy(), truth)
    assert (s.precision, s.recall, s.f1, s.mcc) == (1.0, 1.0, 1.0, 1.0)
    assert s.true_positives == s.predicted == s.actual == int(truth.sum())


def test_predicting_relations_on_a_scene_without_any_scores_zero() -> None:
    s = score_graph(np.eye(3, dtype=bool), np.zeros((3, 3), bool))
    assert (s.precision, s.recall, s.f1, s.mcc) == (0.0, 0.0, 0.0, 0.0)


def test_shapes_must_agree() -> None:
    with pytest.raises(ValueError):
        score_graph(np.zeros((2, 2), bool), np.zeros((3, 3), bool))
