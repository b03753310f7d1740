"""The paper's claim checked from per-scene scores (evaluation/bar.py): verdicts, paired margins, rivals."""

from __future__ import annotations

import numpy as np
import pytest

from services.reproduce import bar


def _scenes(f1: list[float]) -> dict[str, dict[str, float]]:
    return {f"s{k}": {"f1": v, "mcc": v} for k, v in enumerate(f1)}


def _by_claim(checks: list[dict], budget: str) -> dict[str, dict]:
    return {c["claim"]: c for c in checks if c["budget"] == budget}


def test_a_margin_is_paired_over_the_same_scenes() -> None:
    # Scene difficulty varies a lot, the method's edge is a steady +0.02: unpaired intervals of the two
    # means overlap, the paired interval of the difference is exactly +0.02.
    base = list(np.linspace(0.1, 0.9, 30))
    m = bar.paired_margin(_scenes([v + 0.02 for v in base]), _scenes(base), "f1")
    assert m.mean == pytest.approx(0.02) and m.low == pytest.approx(0.02) and m.high == pytest.approx(0.02)


def test_verdicts_by_room_and_budget() -> None:
    rng = np.random.default_rng(0)
    noise = list(rng.normal(0, 0.05, 40))
    scores: bar.Scores = {}
    for budget, ours in (("10%", 0.70), ("20%", 0.80)):
        scores[("Ours-Final", "bathroom", budget)] = _scenes([ours + e for e in noise])
        # a rival 0.01 below at 10% (within its own per-scene noise), 0.05 above at 20%
        rival = 0.69 if budget == "10%" else 0.85
        scores[("Abla-NoBinaryPrior", "bathroom", budget)] = _scenes(
            [rival + e + 0.05 * x for e, x in zip(noise, [1, -1] * 20, strict=True)]  # its own noise, mean 0
        )
        # ours beyond the paper is higher still and must not count as a rival
        scores[("Ours-InfoGain", "bathroom", budget)] = _scenes([0.99] * 40)
        scores[("Ours-PriorOnly", "bathroom", budget)] = _scenes([0.5 + e for e in noise])
        scores[("Random", "bathroom", budget)] = _scenes([0.48 + e for e in noise])
    checks = bar.checks(scores)
    ten, twenty = _by_claim(checks, "10%"), _by_claim(checks, "20%")

    assert ten["best F1 of the paper's methods"]["verdict"] == "holds"
    assert ten["best F1 of the paper's methods"]["rival"] == "Abla-NoBinaryPrior"
    assert "within noise" in ten["best F1 of the paper's methods"]["detail"]
    assert twenty["best F1 of the paper's methods"]["verdict"] == "fails"
    assert "within noise" not in twenty["best F1 of the paper's methods"]["detail"]
    # PriorOnly is 0.02 above Random on every scene: above, but paired, so it holds
    assert ten["PriorOnly far above Random"]["verdict"] == "holds"
    assert ten["posterior above the prior"]["verdict"] == "holds"
    assert twenty["Random near the paper's 0.35"]["verdict"] == "reported"
    assert "Random near the paper's 0.35" not in ten


def test_a_claim_without_its_rows_says_missing() -> None:
    scores: bar.Scores = {("Ours-Final", "kitchen", "10%"): _scenes([0.5, 0.6])}
    ten = _by_claim(bar.checks(scores), "10%")
    assert ten["best F1 of the paper's methods"]["verdict"] == "missing"
    assert ten["PriorOnly far above Random"]["verdict"] == "missing"
    assert not _by_claim(bar.checks(scores), "20%")  # a budget not played has no checks


def test_the_prior_below_random_fails() -> None:
    scores: bar.Scores = {
        ("Ours-PriorOnly", "kitchen", "10%"): _scenes([0.2, 0.3, 0.25]),
        ("Random", "kitchen", "10%"): _scenes([0.4, 0.5, 0.45]),
    }
    assert _by_claim(bar.checks(scores), "10%")["PriorOnly far above Random"]["verdict"] == "fails"


def test_the_overview_has_a_column_pair_per_room_and_blanks_where_a_method_did_not_play() -> None:
    rows = [
        {"method": "Ours-Final", "room_type": "kitchen", "budget": "10%", "f1": 0.5},
        {"method": "Ours-Final", "room_type": "kitchen", "budget": "20%", "f1": 0.7},
        {"method": "Random", "room_type": "bathroom", "budget": "20%", "f1": 0.3},
        {"method": "Random", "room_type": "bathroom", "budget": "stop", "f1": 0.9},
    ]
    headers, body = bar.overview(rows)
    assert headers == ["method", "bathroom 10%", "bathroom 20%", "kitchen 10%", "kitchen 20%"]
    assert body == [["Random", "", "0.300", "", ""], ["**Ours-Final**", "", "", "0.500", "0.700"]]
