"""The tables of ``results/``, computed from saved cells: main (P/R/F1/MCC with 95% bootstrap intervals),
seeds, breakdown by relation kind and by seen/unseen geometry, transfer, edge initialisation and
calibration. Each is a JSON document (``rows``) and a Markdown file with the same figures.

Main-table figures are means over test scenes of per-scene scores (a scene's score first averaged over
seeds); breakdowns pool counts over scenes (most scenes have no self or many-to-many relation, so a
per-scene mean would be over a handful of scenes) and say so.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from services.common.calibration import ECE_FLOOR
from services.reproduce import metrics
from services.reproduce.cells import CellRecord
from services.reproduce.config import EDGE_VARIANTS
from services.reproduce.methods import METHODS, OURS

BUDGET_LABELS = {"0.1": "10%", "0.2": "20%", "stop": "stop"}
SCORE_FIELDS = ("precision", "recall", "f1", "mcc")
METHOD_ORDER = {m.name: k for k, m in enumerate(METHODS)}


def _rank(method: str) -> int:
    base = method.removesuffix("+T").removesuffix(" (held-out scenes)")
    return METHOD_ORDER.get(base, 99) * 3 + method.endswith(" (held-out scenes)") + 2 * method.endswith("+T")


def markdown_table(headers: list[str], rows: list[list[Any]]) -> str:
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "n/a" if np.isnan(v) else f"{v:.3f}"
        return str(v)

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _ci(x: list[float], resamples: int) -> list[float]:
    return [round(v, 4) for v in metrics.bootstrap_mean(x, resamples=resamples).to_list()]


def scene_scores(records: list[CellRecord], use_step: int | None = None) -> dict[str, dict[str, float]]:
    """Per test scene, its scores averaged over the seeds of `records`: {scene_id: {field: value}}.
    use_step: score after that many interactions (0: the prior); None: the final graph."""
    per_scene: dict[str, list[dict[str, float]]] = defaultdict(list)
    for record in records:
        for scene in record.scenes:
            step = scene.final if use_step is None else scene.steps[min(use_step, len(scene.steps) - 1)]
            per_scene[scene.scene_id].append(step.model_dump())
    return {sid: {f: float(np.mean([s[f] for s in seeds])) for f in SCORE_FIELDS} for sid, seeds in per_scene.items()}


def main_scores(records: list[CellRecord]) -> dict[tuple[str, str, str], dict[str, dict[str, float]]]:
    """scene_scores of every main-table row, keyed like its row: (method, room type, budget label)."""
    main = [r for r in records if r.table == "main"]
    return {
        (method, room, BUDGET_LABELS[budget]): scene_scores(cells)
        for (method, room, budget), cells in _group(main, "method", "test_set", "budget").items()
    }


def summarise(records: list[CellRecord], resamples: int, use_step: int | None = None) -> dict[str, Any]:
    """One row's figures from the cells of its seeds: per-scene scores averaged over seeds, then over
    scenes with a bootstrap interval. use_step: score after that many interactions (0: the prior)."""
    scores = scene_scores(records, use_step)
    interactions = [len(scene.touched) for record in records for scene in record.scenes]
    means = {f: [s[f] for s in scores.values()] for f in SCORE_FIELDS}
    row: dict[str, Any] = {f: round(float(np.mean(v)), 4) if v else float("nan") for f, v in means.items()}
    row["ci_f1"] = _ci(means["f1"], resamples)
    row["ci_mcc"] = _ci(means["mcc"], resamples)
    row["scenes"] = len(scores)
    row["seeds"] = sorted({r.seed for r in records})
    row["mean_interactions"] = round(float(np.mean(interactions)), 2) if interactions else 0.0
    row["model_versions"] = sorted({r.model_version for r in records if r.model_version})
    row["trained"] = None if any(r.trained is None for r in records) else all(bool(r.trained) for r in records)
    return row


def _group(records: list[CellRecord], *keys: str) -> dict[tuple, list[CellRecord]]:
    groups: dict[tuple, list[CellRecord]] = defaultdict(list)
    for r in records:
        groups[tuple(getattr(r, k) for k in keys)].append(r)
    return dict(groups)


def _order(key: tuple) -> tuple:
    method, room, budget = key
    return (room, list(BUDGET_LABELS).index(budget), METHOD_ORDER.get(method, 99), method)


def main_rows(records: list[CellRecord], resamples: int) -> list[dict[str, Any]]:
    main = [r for r in records if r.table == "main"]
    rows = []
    groups = _group(main, "method", "test_set", "budget")
    for key in sorted(groups, key=_order):
        method, room, budget = key
        cells = groups[key]
        rows.append(
            {"method": method, "room_type": room, "budget": BUDGET_LABELS[budget], **summarise(cells, resamples)}
        )
    return rows


def seed_rows(records: list[CellRecord]) -> list[dict[str, Any]]:
    rows = []
    for (method, room, budget), cells in sorted(
        _group([r for r in records if r.table == "main"], "method", "test_set", "budget").items(),
        key=lambda kv: _order(kv[0]),
    ):
        if len(cells) < 2:
            continue
        f1 = {c.seed: float(np.mean([s.final.f1 for s in c.scenes])) for c in cells}
        values = list(f1.values())
        rows.append(
            {
                "method": method,
                "room_type": room,
                "budget": BUDGET_LABELS[budget],
                "f1_per_seed": {str(k): round(v, 4) for k, v in sorted(f1.items())},
                "f1_mean": round(float(np.mean(values)), 4),
                "f1_std": round(float(np.std(values, ddof=1)), 4),
            }
        )
    return rows


def _pooled(scenes: list, attr: str) -> dict[str, dict[str, float]]:
    totals: dict[str, dict[str, int]] = defaultdict(lambda: {"tp": 0, "predicted": 0, "actual": 0})
    for scene in scenes:
        for group, counts in getattr(scene, attr).items():
            for k, v in counts.items():
                totals[group][k] += v
    out = {}
    for group, c in totals.items():
        p, r, f1 = metrics.counts_f1(c["tp"], c["predicted"], c["actual"])
        out[group] = {"precision": round(p, 4), "recall": round(r, 4), "f1": round(f1, 4), **c}
    return out


def breakdown_rows(records: list[CellRecord]) -> list[dict[str, Any]]:
    """At the 20% budget: pooled P/R/F1 by relation kind and by geometry group, per method and room."""
    chosen = [r for r in records if r.table == "main" and r.budget == "0.2"]
    rows = []
    for (method, room), cells in sorted(
        _group(chosen, "method", "test_set").items(), key=lambda kv: (kv[0][1], METHOD_ORDER.get(kv[0][0], 99))
    ):
        scenes = [s for c in cells for s in c.scenes]
        rows.append(
            {
                "method": method,
                "room_type": room,
                "kinds": _pooled(scenes, "kinds"),
                "geometry": _pooled(scenes, "geometry"),
            }
        )
    return rows


def transfer_rows(records: list[CellRecord], resamples: int) -> list[dict[str, Any]]:
    chosen = [
        r
        for r in records
        if r.method == OURS.name
        and r.budget == "0.2"
        and r.seed == 0
        and (r.table == "transfer" or (r.table == "main"))
    ]
    rows = []
    for (train, test), cells in sorted(_group(chosen, "train_room", "test_set").items()):
        rows.append({"train_room": train, "test_set": test, **summarise(cells, resamples)})
    return rows


def edge_rows(records: list[CellRecord], resamples: int) -> list[dict[str, Any]]:
    rows = []
    order = {f"Edges: {k}": i for i, k in enumerate(EDGE_VARIANTS)}
    chosen = [r for r in records if r.table == "edges"]
    for (method, room), cells in sorted(
        _group(chosen, "method", "test_set").items(), key=lambda kv: (kv[0][1], order.get(kv[0][0], 99))
    ):
        prior = summarise(cells, resamples, use_step=0)
        post = summarise(cells, resamples)
        rows.append(
            {
                "variant": method.removeprefix("Edges: "),
                "room_type": room,
                "edge_init": cells[0].edge_init,
                "prior_f1": prior["f1"],
                "prior_ci_f1": prior["ci_f1"],
                "f1": post["f1"],
                "ci_f1": post["ci_f1"],
                "mcc": post["mcc"],
                "scenes": post["scenes"],
            }
        )
    return rows


def budget_rule_rows(records: list[CellRecord], resamples: int) -> list[dict[str, Any]]:
    """Random under this system's budget rule (the main table's) and under the paper's release's, per
    room type and budget: F1 with its interval and the mean number of interactions each rule allowed."""
    rules = {"floor": [r for r in records if r.table == "main" and r.method == "Random"]}
    rules["release"] = [r for r in records if r.table == "budget_rule"]
    rows = []
    for rule, cells in rules.items():
        for (room, budget), group in sorted(_group(cells, "test_set", "budget").items()):
            if budget == "stop":
                continue
            summary = summarise(group, resamples)
            rows.append(
                {
                    "rule": rule,
                    "room_type": room,
                    "budget": BUDGET_LABELS[budget],
                    **{k: summary[k] for k in ("f1", "ci_f1", "mcc", "scenes", "seeds", "mean_interactions")},
                }
            )
    return rows


def _bins(scenes: list, which: str) -> dict[str, list] | None:
    bins = None
    for s in scenes:
        bins = metrics.add_reliability(bins, s.reliability[which])
    return bins


def _ece(bins: dict[str, list] | None, floor: float = 0.0) -> float:
    return metrics.expected_calibration_error(bins, floor) if bins else float("nan")


def calibration_rows(records: list[CellRecord], resamples: int) -> list[dict[str, Any]]:
    """ECE of the prior and of the final posterior (unobserved rows) at 20%; for Ours-Final, the same
    and the main figures before and after temperature scaling on the held-out test scenes."""
    rows = []
    model_methods = {m.name for m in METHODS if m.belief in ("posterior", "binary_prior", "interaction_exploration")}
    chosen = [
        r
        for r in records
        if r.budget == "0.2"
        and r.seed == 0
        and r.table in ("main", "calibrated")
        and (r.method in model_methods or r.table == "calibrated")
    ]
    groups = _group(chosen, "table", "method", "test_set")
    for calibrated in (r for r in chosen if r.table == "calibrated"):  # Ours-Final on the same held-out scenes
        held_out = {s.scene_id for s in calibrated.scenes}
        for base in groups.get(("main", OURS.name, calibrated.test_set), []):
            restricted = base.model_copy(update={"scenes": [s for s in base.scenes if s.scene_id in held_out]})
            groups[("held_out", OURS.name + " (held-out scenes)", calibrated.test_set)] = [restricted]
    for (_table, method, room), cells in sorted(groups.items(), key=lambda kv: (kv[0][2], _rank(kv[0][1]))):
        scenes = [s for c in cells for s in c.scenes]
        bins_prior, bins_post = _bins(scenes, "prior"), _bins(scenes, "posterior")
        rows.append(
            {
                "method": method,
                "room_type": room,
                "scenes": len(scenes),
                "temperature": cells[0].temperature,
                "ece_prior": round(_ece(bins_prior, ECE_FLOOR), 4),
                "ece_posterior": round(_ece(bins_post, ECE_FLOOR), 4),
                "ece_prior_all": round(_ece(bins_prior), 4),
                "ece_posterior_all": round(_ece(bins_post), 4),
                "bins_prior": bins_prior,
                "bins_posterior": bins_post,
            }
        )
    return rows


def calibration_effect_rows(records: list[CellRecord], resamples: int) -> list[dict[str, Any]]:
    """Ours-Final against Ours-Final+T on the same held-out scenes, every budget."""
    rows = []
    for calibrated in (r for r in records if r.table == "calibrated"):
        held_out = {s.scene_id for s in calibrated.scenes}
        base = [
            r
            for r in records
            if r.table == "main"
            and r.method == OURS.name
            and r.seed == 0
            and r.test_set == calibrated.test_set
            and r.budget == calibrated.budget
        ]
        if not base:
            continue
        restricted = base[0].model_copy(update={"scenes": [s for s in base[0].scenes if s.scene_id in held_out]})
        before, after = summarise([restricted], resamples), summarise([calibrated], resamples)
        rows.append(
            {
                "room_type": calibrated.test_set,
                "budget": BUDGET_LABELS[calibrated.budget],
                "temperature": calibrated.temperature,
                "scenes": after["scenes"],
                "f1_before": before["f1"],
                "f1_after": after["f1"],
                "mcc_before": before["mcc"],
                "mcc_after": after["mcc"],
                "interactions_before": before["mean_interactions"],
                "interactions_after": after["mean_interactions"],
            }
        )
    return sorted(rows, key=lambda r: (r["room_type"], list(BUDGET_LABELS.values()).index(r["budget"])))


def write_json(path: Path, document: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(document, indent=2, allow_nan=True, default=str))
    tmp.replace(path)
