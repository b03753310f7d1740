"""The paper's main table beside ours, cell by cell, and each of its claims checked on our cells.

The figures are the paper's Table 1 (precision, recall, F1, MCC per method, room type and budget;
docs/reference.md, Baselines and the paper's figures). Its claims are the sentences of its results
section that compare two methods; each is checked per room type and budget with the paired 95%
bootstrap interval of the F1 margin over the test scenes both methods played (``bar.paired_margin``):
it **holds** where the interval is above 0, **does not hold** where it is below 0, and is **within
noise** where it spans 0.
"""

from __future__ import annotations

from typing import Any

from services.reproduce.bar import BUDGETS, Scores, paired_margin
from services.reproduce.methods import OURS

ROOMS = ("bathroom", "bedroom", "living_room", "kitchen")  # the paper's column order

# method -> budget -> room -> (P, R, F1, MCC), as printed in the paper's Table 1
_P = dict[str, dict[str, tuple[float, float, float, float]]]
PAPER: dict[str, _P] = {
    "Random": {
        "10%": dict(zip(ROOMS, [(1.0, 0.108, 0.195, 0.317), (1.0, 0.109, 0.197, 0.258),
                                (1.0, 0.102, 0.185, 0.257), (1.0, 0.126, 0.224, 0.282)], strict=True)),
        "20%": dict(zip(ROOMS, [(1.0, 0.232, 0.377, 0.438), (1.0, 0.201, 0.335, 0.427),
                                (1.0, 0.216, 0.355, 0.427), (1.0, 0.209, 0.346, 0.402)], strict=True)),
    },
    "Abla-NoBinaryPrior": {
        "10%": dict(zip(ROOMS, [(0.637, 0.952, 0.759, 0.774), (0.476, 0.945, 0.628, 0.666),
                                (0.297, 0.850, 0.425, 0.488), (0.553, 0.863, 0.671, 0.687)], strict=True)),
        "20%": dict(zip(ROOMS, [(0.724, 0.979, 0.828, 0.838), (0.841, 0.980, 0.897, 0.903),
                                (0.617, 0.940, 0.715, 0.743), (0.700, 0.921, 0.788, 0.798)], strict=True)),
    },
    "Abla-NoScenePrior": {
        "10%": dict(zip(ROOMS, [(1.0, 0.274, 0.422, 0.515), (0.870, 0.178, 0.287, 0.383),
                                (0.774, 0.578, 0.648, 0.661), (0.663, 0.734, 0.686, 0.690)], strict=True)),
        "20%": dict(zip(ROOMS, [(1.0, 0.530, 0.677, 0.717), (0.980, 0.449, 0.598, 0.650),
                                (0.851, 0.733, 0.776, 0.783), (0.783, 0.855, 0.809, 0.813)], strict=True)),
    },
    "Abla-RandomExplore": {
        "10%": dict(zip(ROOMS, [(0.543, 0.934, 0.683, 0.708), (0.348, 0.908, 0.497, 0.556),
                                (0.516, 0.845, 0.634, 0.656), (0.597, 0.799, 0.680, 0.687)], strict=True)),
        "20%": dict(zip(ROOMS, [(0.617, 0.954, 0.745, 0.763), (0.461, 0.948, 0.610, 0.653),
                                (0.631, 0.926, 0.743, 0.760), (0.776, 0.906, 0.832, 0.835)], strict=True)),
    },
    "Abla-RandomAdapt": {
        "10%": dict(zip(ROOMS, [(0.739, 0.891, 0.805, 0.813), (0.706, 0.866, 0.767, 0.776),
                                (0.710, 0.739, 0.715, 0.720), (0.585, 0.701, 0.635, 0.624)], strict=True)),
        "20%": dict(zip(ROOMS, [(0.773, 0.915, 0.834, 0.820), (0.720, 0.881, 0.781, 0.788),
                                (0.743, 0.772, 0.748, 0.749), (0.618, 0.714, 0.659, 0.668)], strict=True)),
    },
    "Interaction-Exploration": {
        "10%": dict(zip(ROOMS, [(1.0, 0.327, 0.482, 0.561), (0.681, 0.594, 0.618, 0.626),
                                (0.952, 0.477, 0.620, 0.663), (0.950, 0.176, 0.282, 0.385)], strict=True)),
        "20%": dict(zip(ROOMS, [(1.0, 0.528, 0.683, 0.720), (0.742, 0.668, 0.688, 0.695),
                                (0.972, 0.627, 0.748, 0.772), (1.0, 0.334, 0.478, 0.556)], strict=True)),
    },
    OURS.name: {
        "10%": dict(zip(ROOMS, [(0.810, 0.960, 0.875, 0.878), (0.765, 0.956, 0.843, 0.851),
                                (0.801, 0.861, 0.825, 0.827), (0.667, 0.789, 0.718, 0.721)], strict=True)),
        "20%": dict(zip(ROOMS, [(0.937, 0.984, 0.957, 0.958), (0.877, 0.987, 0.924, 0.927),
                                (0.892, 0.924, 0.903, 0.905), (0.848, 0.890, 0.864, 0.865)], strict=True)),
    },
}  # fmt: skip

# (the claim as the paper words it, the method it says is higher, the one it says is lower)
CLAIMS: tuple[tuple[str, str, str], ...] = (
    ("the learned prior alone outperforms Random by a large margin", "Ours-PriorOnly", "Random"),
    ("test-time interactions and posterior adaptation improve on the prior", OURS.name, "Ours-PriorOnly"),
    ("the binary prior helps (SR-Prior-Net started from a sparse graph)", OURS.name, "Abla-NoBinaryPrior"),
    ("the scene prior helps (SR-Prior-Net over BR-Prior-Net alone)", OURS.name, "Abla-NoScenePrior"),
    ("the exploration policy beats random exploration of the training scenes", OURS.name, "Abla-RandomExplore"),
    ("the fast-interactive-adaptation strategy beats random picks", OURS.name, "Abla-RandomAdapt"),
    ("Ours-Final beats Interaction-Exploration", OURS.name, "Interaction-Exploration"),
)


def side_by_side(main_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per room type, budget and method of the paper's table: the paper's F1 and MCC beside ours (with
    our interval), and ours minus the paper's."""
    ours = {(r["method"], r["room_type"], r["budget"]): r for r in main_rows}
    rows = []
    for room in ROOMS:
        for budget in BUDGETS:
            for method, by_budget in PAPER.items():
                _, _, f1, mcc = by_budget[budget][room]
                row = ours.get((method, room, budget))
                rows.append(
                    {
                        "room_type": room,
                        "budget": budget,
                        "method": method,
                        "paper_f1": f1,
                        "paper_mcc": mcc,
                        "f1": row["f1"] if row else None,
                        "ci_f1": row["ci_f1"] if row else None,
                        "mcc": row["mcc"] if row else None,
                        "f1_minus_paper": round(row["f1"] - f1, 4) if row else None,
                        "seeds": row["seeds"] if row else [],
                    }
                )
    return rows


def verdict(low: float, high: float) -> str:
    return "holds" if low > 0 else "does not hold" if high < 0 else "within noise"


def claim_checks(scores: Scores) -> list[dict[str, Any]]:
    """Every claim in every room type and budget: its paired F1 margin, interval and verdict (or
    "missing" where one of the two methods has no cells there)."""
    out = []
    for claim, high, low in CLAIMS:
        for room in ROOMS:
            for budget in BUDGETS:
                a, b = scores.get((high, room, budget)), scores.get((low, room, budget))
                base: dict[str, Any] = {
                    "claim": claim,
                    "higher": high,
                    "lower": low,
                    "room_type": room,
                    "budget": budget,
                }
                if not a or not b:
                    out.append({**base, "verdict": "missing"})
                    continue
                m = paired_margin(a, b, "f1")
                out.append(
                    {
                        **base,
                        "margin": round(m.mean, 4),
                        "ci": [round(m.low, 4), round(m.high, 4)],
                        "verdict": verdict(m.low, m.high),
                    }
                )
    return out


def claim_sentences(checks: list[dict[str, Any]]) -> list[str]:
    """One sentence per claim: in how many cells it holds, does not hold, is within noise, and where
    it does not hold, by how much."""
    sentences = []
    for claim, high, low in CLAIMS:
        mine = [c for c in checks if c["claim"] == claim and c["verdict"] != "missing"]
        if not mine:
            sentences.append(f"**{claim.capitalize()}** ({high} > {low}): no cells to check.")
            continue
        count = {v: sum(c["verdict"] == v for c in mine) for v in ("holds", "within noise", "does not hold")}
        against = [
            f"{c['room_type']} {c['budget']} {c['margin']:+.3f} [{c['ci'][0]:+.3f}, {c['ci'][1]:+.3f}]"
            for c in mine
            if c["verdict"] == "does not hold"
        ]
        head = f"**{claim[0].upper() + claim[1:]}** ({high} > {low}): "
        unanimous = [v for v, k in count.items() if k == len(mine)]
        if unanimous:
            sentences.append(
                head + f"{unanimous[0]} in all {len(mine)} cells" + (f" ({'; '.join(against)})." if against else ".")
            )
            continue
        text = (
            head + f"holds in part: in {count['holds']} of {len(mine)} cells, within noise in "
            f"{count['within noise']}, does not hold in {count['does not hold']}"
        )
        sentences.append(text + (f" ({'; '.join(against)})." if against else "."))
    return sentences
