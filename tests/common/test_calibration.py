"""Calibration maps, checked by hand: ECE over the entries the decisions read, fits that recover a known
distortion, observed rows left exact, and a choice made on held-out scenes."""

from __future__ import annotations

import numpy as np
import pytest

from services.common.calibration import Calibration, choose, ece, fit


def test_ece_over_beliefs_above_the_floor_by_hand() -> None:
    p = np.array([0.01, 0.02, 0.15, 0.15, 0.95, 0.95])
    y = np.array([0, 0, 1, 1, 1, 0])
    # all: bin 0 (0.01, 0.02 -> 0.015 vs 0), bin 1 (0.15 vs 1), bin 9 (0.95 vs 0.5), weighted 2/6 each
    assert ece(p, y) == pytest.approx((0.015 + 0.85 + 0.45) * 2 / 6)
    # >= 0.1: the near-zero entries are left out, the rest weighted over 4
    assert ece(p, y, floor=0.1) == pytest.approx((0.85 + 0.45) * 2 / 4)
    assert ece(np.array([0.01]), np.array([0]), floor=0.1) == 0.0


def test_a_temperature_is_recovered_and_observed_rows_stay_exact() -> None:
    rng = np.random.default_rng(0)
    logits = rng.normal(-3.0, 2.0, 100_000)
    y = rng.random(logits.size) < 1 / (1 + np.exp(-logits))
    overconfident = 1 / (1 + np.exp(-2.0 * logits))  # twice the true logit
    fitted = fit(overconfident, y, "temperature")
    assert fitted.params[0] == pytest.approx(2.0, rel=0.05)
    assert ece(fitted.apply(overconfident), y, floor=0.1) < 0.3 * ece(overconfident, y, floor=0.1)
    observed = np.array([[0.0, 1.0, 0.7]])
    assert fitted.apply(observed)[0, :2].tolist() == [0.0, 1.0] and fitted.apply(observed)[0, 2] < 0.7
    assert Calibration.from_dict(fitted.to_dict()) == fitted


def test_the_choice_is_made_on_held_out_scenes_and_identity_stays_when_calibrated() -> None:
    rng = np.random.default_rng(1)
    p = rng.beta(0.3, 3.0, 50_000)
    y = rng.random(p.size) < p  # already calibrated
    scenes = rng.integers(0, 20, p.size)
    choice = choose(p, y, scenes)
    assert set(choice.held_out) == {"identity", "temperature", "platt", "beta"}
    best = min(v["nll"] for v in choice.held_out.values())
    assert choice.held_out["identity"]["nll"] == pytest.approx(best, abs=2e-4)
    assert ece(choice.calibration.apply(p), y, floor=0.1) < 0.02


def test_beta_calibration_recovers_a_distortion_platt_cannot() -> None:
    """Truth sigmoid(1.5 ln p - 0.5 ln(1 - p) - 1): the tails bent differently, which one slope (Platt)
    cannot follow; the beta map recovers its parameters and calibrates the decision range."""
    rng = np.random.default_rng(2)
    p = np.clip(rng.beta(0.4, 4.0, 60_000), 1e-4, 1 - 1e-4)
    truth = 1 / (1 + np.exp(-(1.5 * np.log(p) - 0.5 * np.log1p(-p) - 1.0)))
    y = rng.random(p.size) < truth
    beta = fit(p, y, "beta")
    assert beta.params == pytest.approx([1.5, 0.5, -1.0], abs=0.1)
    platt = fit(p, y, "platt")
    assert ece(beta.apply(p), y, floor=0.1) < 0.5 * ece(platt.apply(p), y, floor=0.1)
    assert Calibration.from_dict(beta.to_dict()) == beta
    grid = np.linspace(0.01, 0.99, 99)
    assert (np.diff(beta.apply(grid)) >= 0).all()  # monotone: a belief's order is kept
    assert beta.apply(np.array([0.0, 1.0])).tolist() == [0.0, 1.0]  # observed entries stay exact
