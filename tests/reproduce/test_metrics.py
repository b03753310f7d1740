"""Metrics of the evaluation tables: per-scene scores against a hand computation and scikit-learn,
the bootstrap interval, relation-kind masks and calibration (ECE, temperature)."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import f1_score, matthews_corrcoef, precision_score, recall_score

from services.common.scoring import score_graph
from services.reproduce import metrics


def test_scores_of_a_hand_computed_graph() -> None:
    truth = np.zeros((3, 3), dtype=bool)
    truth[0, 1] = truth[0, 2] = truth[2, 2] = True  # 3 relations
    predicted = np.zeros((3, 3), dtype=bool)
    predicted[0, 1] = predicted[1, 0] = True  # one right, one wrong
    s = score_graph(predicted, truth)
    # tp 1, fp 1, fn 2, tn 5: P 1/2, R 1/3, F1 2PR/(P+R) = 0.4, MCC (5 - 2) / sqrt(2 * 3 * 6 * 7)
    assert (s.precision, s.recall) == (0.5, pytest.approx(1 / 3))
    assert s.f1 == pytest.approx(0.4)
    assert s.mcc == pytest.approx(3 / np.sqrt(2 * 3 * 6 * 7))


def test_scores_agree_with_scikit_learn_on_random_graphs() -> None:
    rng = np.random.default_rng(0)
    for trial in range(40):
        n = int(rng.integers(2, 30))
        truth = rng.random((n, n)) < rng.uniform(0.02, 0.3)
        predicted = rng.random((n, n)) < rng.uniform(0.02, 0.5)
        truth[0, 0] = True  # at least one relation, as every benchmark scene has
        s = score_graph(predicted, truth)
        y, p = truth.ravel(), predicted.ravel()
        assert s.precision == pytest.approx(precision_score(y, p, zero_division=0)), trial
        assert s.recall == pytest.approx(recall_score(y, p, zero_division=0)), trial
        assert s.f1 == pytest.approx(f1_score(y, p, zero_division=0)), trial
        assert s.mcc == pytest.approx(matthews_corrcoef(y, p), abs=1e-12), trial


def test_bootstrap_interval_covers_the_mean_and_shrinks_with_more_scenes() -> None:
    rng = np.random.default_rng(1)
    small = metrics.bootstrap_mean(rng.normal(0.6, 0.1, 20), seed=0)
    large = metrics.bootstrap_mean(rng.normal(0.6, 0.1, 800), seed=0)
    assert small.low < small.mean < small.high
    assert large.high - large.low < (small.high - small.low) / 3
    # the normal approximation of a mean's 95% interval: +-1.96 sd / sqrt(n)
    assert large.high - large.low == pytest.approx(2 * 1.96 * 0.1 / np.sqrt(800), rel=0.2)
    assert abs(large.mean - 0.6) < 0.02
    single = metrics.bootstrap_mean([0.3])
    assert (single.low, single.mean, single.high) == (0.3, 0.3, 0.3)
    assert np.isnan(metrics.bootstrap_mean([]).mean)


def test_kind_masks_split_entries_and_true_relations() -> None:
    kinds = {(0, 0): "one_to_one", (0, 1): "many_to_many", (2, 1): "one_to_one"}
    masks = metrics.kind_masks(kinds, 3)
    assert masks["self"].sum() == 3 and masks["binary"].sum() == 6
    assert not (masks["self"] & masks["binary"]).any()
    assert {tuple(x) for x in np.argwhere(masks["one_to_one"])} == {(0, 0), (2, 1)}
    predicted = np.zeros((3, 3), dtype=bool)
    predicted[0, 0] = predicted[1, 1] = True
    truth = np.zeros((3, 3), dtype=bool)
    for i, j in kinds:
        truth[i, j] = True
    assert metrics.masked_counts(predicted, truth, masks["self"]) == {"tp": 1, "predicted": 2, "actual": 1}
    assert metrics.masked_counts(predicted, truth, masks["one_to_one"])["tp"] == 1


def test_expected_calibration_error_by_hand() -> None:
    belief = np.array([[0.05, 0.05], [0.95, 0.95]])
    truth = np.array([[False, False], [True, False]])
    bins = metrics.reliability_counts(belief, truth)
    assert bins["count"][0] == 2 and bins["count"][9] == 2
    # bin 0: mean belief 0.05, frequency 0 -> gap 0.05; bin 9: mean 0.95, frequency 0.5 -> gap 0.45
    assert metrics.expected_calibration_error(bins) == pytest.approx((2 * 0.05 + 2 * 0.45) / 4)
    both = metrics.add_reliability(bins, bins)
    assert both["count"][0] == 4 and metrics.expected_calibration_error(both) == pytest.approx(0.25)
    # over beliefs >= 0.1 only bin 9 is left: the near-certain-no entries no longer dilute its gap
    assert metrics.expected_calibration_error(bins, floor=0.1) == pytest.approx(0.45)


def test_the_floored_ece_from_bins_is_the_ece_over_the_entries_above_the_floor() -> None:
    from services.common.calibration import ece

    rng = np.random.default_rng(0)
    belief = rng.beta(0.3, 2.0, size=(40, 40))
    truth = rng.uniform(size=belief.shape) < belief * 0.7
    bins = metrics.reliability_counts(belief, truth)
    assert metrics.expected_calibration_error(bins, floor=0.1) == pytest.approx(ece(belief, truth, floor=0.1))
    assert metrics.expected_calibration_error(bins) == pytest.approx(ece(belief, truth))
    with pytest.raises(ValueError, match="bin edge"):
        metrics.expected_calibration_error(bins, floor=0.15)


def test_temperature_recovers_an_overconfident_belief() -> None:
    rng = np.random.default_rng(2)
    logits = rng.normal(0, 2, 20000)
    truth = rng.random(20000) < 1 / (1 + np.exp(-logits))  # calibrated at T = 1 ...
    overconfident = 1 / (1 + np.exp(-3 * logits))  # ... stated three times too sharply
    t = metrics.fit_temperature([overconfident], [truth])
    assert t == pytest.approx(3.0, rel=0.1)
    fixed = metrics.apply_temperature(overconfident, t)
    before = metrics.expected_calibration_error(metrics.reliability_counts(overconfident, truth))
    after = metrics.expected_calibration_error(metrics.reliability_counts(fixed, truth))
    assert after < before / 3
    exact = metrics.apply_temperature(np.array([0.0, 1.0, 0.5]), 2.0)
    assert exact.tolist() == [0.0, 1.0, 0.5]
