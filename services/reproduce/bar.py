"""The paper's claim, checked per room type from the saved cells, so that what the README says about
it is computed, not read off by hand (the bar the paper's tables are held to):

- Ours-Final has the best F1, and the best MCC, of the paper's methods at the 10% and 20% budgets;
- Ours-PriorOnly is far above Random;
- the posterior is above the prior (Ours-Final at the budget against Ours-PriorOnly);
- Random at 20% is reported next to the paper's 0.35, without a verdict (the paper gives no interval).

Every method plays the same test scenes, so a margin gets a paired 95% bootstrap interval (per-scene
differences resampled over scenes), tighter and more honest than whether two rows' intervals overlap.
"Best" holds when the mean is highest, and the interval says whether that is more than noise; "above"
holds only when the interval of the margin is above 0. Methods beyond the paper (``Method.paper``
False, e.g. Ours-InfoGain) are not rivals of the claim. A check whose rows are missing says so.
"""

from __future__ import annotations

from typing import Any

from services.reproduce import metrics
from services.reproduce.methods import BY_NAME, OURS

BUDGETS = ("10%", "20%")
PAPER_RANDOM_F1_20 = 0.35  # docs/reference.md, Baselines and the paper's figures: Random at 20%
Scores = dict[tuple[str, str, str], dict[str, dict[str, float]]]  # tables.main_scores


def paired_margin(a: dict[str, dict[str, float]], b: dict[str, dict[str, float]], field: str) -> metrics.Interval:
    """Mean of a - b over the scenes both played, with its paired bootstrap interval."""
    common = sorted(set(a) & set(b))
    return metrics.bootstrap_mean([a[s][field] - b[s][field] for s in common])


def _compare(scores: Scores, room: str, budget: str, high: str, low: str, field: str) -> tuple[metrics.Interval, str]:
    """(paired interval of high - low, a sentence with the figures)."""
    a, b = scores[(high, room, budget)], scores[(low, room, budget)]
    m = paired_margin(a, b, field)
    return m, (
        f"{high} {_mean(a, field):.3f} against {low} {_mean(b, field):.3f}: margin {m.mean:+.3f}, "
        f"paired 95% [{m.low:+.3f}, {m.high:+.3f}]"
    )


def _mean(scenes: dict[str, dict[str, float]], field: str) -> float:
    return sum(s[field] for s in scenes.values()) / len(scenes)


def _best(scores: Scores, room: str, budget: str, field: str) -> dict[str, Any]:
    rivals = [
        m for (m, r, b) in scores if (r, b) == (room, budget) and m != OURS.name and m in BY_NAME and BY_NAME[m].paper
    ]
    if (OURS.name, room, budget) not in scores or not rivals:
        return {"verdict": "missing", "detail": f"needs {OURS.name} and another of the paper's methods"}

    rival = max(rivals, key=lambda m: _mean(scores[(m, room, budget)], field))
    margin, detail = _compare(scores, room, budget, OURS.name, rival, field)
    best = _mean(scores[(OURS.name, room, budget)], field) > _mean(scores[(rival, room, budget)], field)
    if margin.low <= 0 <= margin.high:
        detail += " (within noise)"
    return {"verdict": "holds" if best else "fails", "detail": detail, "rival": rival}


def _above(scores: Scores, room: str, budget: str, high: str, low: str) -> dict[str, Any]:
    if (high, room, budget) not in scores or (low, room, budget) not in scores:
        return {"verdict": "missing", "detail": f"needs {high} and {low}"}
    margin, detail = _compare(scores, room, budget, high, low, "f1")
    return {"verdict": "holds" if margin.low > 0 else "fails", "detail": detail}


def checks(scores: Scores) -> list[dict[str, Any]]:
    """One row per room type, budget played (10%, 20%) and claim: verdict ("holds", "fails", "missing",
    "reported")."""
    out = []
    for room in sorted({r for (_, r, _) in scores}):
        for budget in [b for b in BUDGETS if any(key[1:] == (room, b) for key in scores)]:
            found = [
                ("best F1 of the paper's methods", _best(scores, room, budget, "f1")),
                ("best MCC of the paper's methods", _best(scores, room, budget, "mcc")),
                ("PriorOnly far above Random", _above(scores, room, budget, "Ours-PriorOnly", "Random")),
                ("posterior above the prior", _above(scores, room, budget, OURS.name, "Ours-PriorOnly")),
            ]
            random = scores.get(("Random", room, budget))
            if budget == "20%" and random:
                detail = f"Random {_mean(random, 'f1'):.3f} against the paper's {PAPER_RANDOM_F1_20}"
                found.append(("Random near the paper's 0.35", {"verdict": "reported", "detail": detail}))
            out += [{"room_type": room, "budget": budget, "claim": claim, **result} for claim, result in found]
    return out


def compact_rows(main_rows: list[dict[str, Any]]) -> dict[str, list[list[str]]]:
    """Per room type: method, then 'F1 [interval] (MCC)' at 10% / 20% and the stop mode's F1 with its
    mean number of interactions; the layout of the README's tables."""
    cells: dict[str, dict[str, dict[str, dict]]] = {}
    for row in main_rows:
        cells.setdefault(row["room_type"], {}).setdefault(row["method"], {})[row["budget"]] = row

    def fmt(r: dict | None, stop: bool = False) -> str:
        if r is None:
            return ""
        if stop:
            return f"{r['f1']:.3f} ({r['mean_interactions']:.1f})"
        return f"{r['f1']:.3f} [{r['ci_f1'][0]:.3f}, {r['ci_f1'][1]:.3f}] ({r['mcc']:.3f})"

    order = list(BY_NAME)
    return {
        room: [
            [f"**{m}**" if m == OURS.name else m, fmt(b.get("10%")), fmt(b.get("20%")), fmt(b.get("stop"), stop=True)]
            for m, b in sorted(methods.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else 99)
        ]
        for room, methods in sorted(cells.items())
    }


def overview(main_rows: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """(headers, rows) of F1 at 10% / 20% for every method (rows) and room type (column pairs)."""
    rooms = sorted({r["room_type"] for r in main_rows})
    f1 = {(r["method"], r["room_type"], r["budget"]): r["f1"] for r in main_rows}
    methods = [m for m in BY_NAME if any(key[0] == m for key in f1)]
    headers = ["method", *[f"{room} {b}" for room in rooms for b in BUDGETS]]
    body = [
        [
            f"**{m}**" if m == OURS.name else m,
            *[f"{f1[(m, room, b)]:.3f}" if (m, room, b) in f1 else "" for room in rooms for b in BUDGETS],
        ]
        for m in methods
    ]
    return headers, body
