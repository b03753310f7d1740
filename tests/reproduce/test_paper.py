"""The paper's table beside ours and its claims checked with paired intervals (pure functions)."""

from __future__ import annotations

import numpy as np

from services.reproduce import paper


def _scores(mean: float, scenes: int = 40, noise: float = 0.05, seed: int = 0) -> dict[str, dict[str, float]]:
    rng = np.random.default_rng(seed)
    return {f"s{i}": {"f1": float(mean + noise * rng.standard_normal()), "mcc": mean} for i in range(scenes)}


def test_a_claim_holds_fails_or_is_noise_by_its_paired_interval() -> None:
    base = _scores(0.6)
    scores = {
        ("Ours-PriorOnly", "bathroom", "10%"): {k: {**v, "f1": v["f1"] + 0.2} for k, v in base.items()},
        ("Random", "bathroom", "10%"): base,
        ("Ours-Final", "bathroom", "10%"): {k: {**v, "f1": v["f1"] - 0.05} for k, v in base.items()},
        ("Abla-RandomAdapt", "bathroom", "10%"): _scores(0.55, seed=1),  # Ours-Final's mean, independent noise
    }
    checks = {(c["higher"], c["lower"], c["room_type"], c["budget"]): c for c in paper.claim_checks(scores)}
    assert checks[("Ours-PriorOnly", "Random", "bathroom", "10%")]["verdict"] == "holds"
    assert checks[("Ours-Final", "Ours-PriorOnly", "bathroom", "10%")]["verdict"] == "does not hold"
    noisy = checks[("Ours-Final", "Abla-RandomAdapt", "bathroom", "10%")]
    assert noisy["verdict"] == "within noise" and noisy["ci"][0] < 0 < noisy["ci"][1]
    assert checks[("Ours-PriorOnly", "Random", "kitchen", "20%")]["verdict"] == "missing"

    sentences = paper.claim_sentences(paper.claim_checks(scores))
    assert sentences[0].endswith("holds in all 1 cells.")
    assert "does not hold in all 1 cells (bathroom 10% -0.250" in sentences[1]
    assert sentences[2].endswith("no cells to check.")  # Abla-NoBinaryPrior was not played


def test_the_side_by_side_table_has_every_cell_of_the_paper_and_ours_beside_it() -> None:
    ours = [{"method": "Ours-Final", "room_type": "kitchen", "budget": "20%", "f1": 0.8, "ci_f1": [0.7, 0.9],
             "mcc": 0.81, "seeds": [0, 1, 2]}]  # fmt: skip
    rows = paper.side_by_side(ours)
    assert len(rows) == 4 * 2 * len(paper.PAPER)  # rooms x budgets x the paper's methods
    row = next(r for r in rows if (r["method"], r["room_type"], r["budget"]) == ("Ours-Final", "kitchen", "20%"))
    assert (row["paper_f1"], row["f1"], row["f1_minus_paper"], row["seeds"]) == (0.864, 0.8, -0.064, [0, 1, 2])
    assert all(r["f1"] is None for r in rows if r is not row)
