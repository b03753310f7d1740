"""From task results to a submission's figures: per room type and budget, the means over scenes of the
per-scene P / R / F1 / MCC (as the evaluation tables average them) and of the interactions spent; for
the leaderboard, the means of those over room types."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable

import numpy as np

from services.common.schemas.submissions import RoomScores
from services.evaluator.records import TaskResult

METRICS = ("f1", "mcc", "precision", "recall", "interactions")
LATENCY_COLUMNS = ("step_ms_p50", "step_ms_p95")  # per-step latency of a policy server, over all its acts


def step_latency(results: Iterable[TaskResult]) -> dict[str, float] | None:
    """p50 / p95 (ms) of every act call's round trip, and how many there were; None without any."""
    steps = [ms for r in results for ms in r.step_ms]
    if not steps:
        return None
    p50, p95 = np.percentile(steps, [50, 95])
    return {"step_ms_p50": round(float(p50), 2), "step_ms_p95": round(float(p95), 2), "steps": float(len(steps))}


def room_scores(results: Iterable[TaskResult]) -> list[RoomScores]:
    groups: dict[tuple[str, float], list[TaskResult]] = defaultdict(list)
    for r in results:
        groups[(r.room_type, r.budget_fraction)].append(r)
    out = []
    for (room_type, budget), rows in sorted(groups.items()):
        out.append(
            RoomScores(
                room_type=room_type,
                budget=budget,
                scenes=len(rows),
                precision=float(np.mean([r.precision for r in rows])),
                recall=float(np.mean([r.recall for r in rows])),
                f1=float(np.mean([r.f1 for r in rows])),
                mcc=float(np.mean([r.mcc for r in rows])),
                mean_interactions=float(np.mean([r.interactions for r in rows])),
            )
        )
    return out


def column(metric: str, budget: float) -> str:
    return f"{metric}@{budget:g}"


def overall(rooms: list[RoomScores]) -> dict[str, float]:
    """'f1@0.2' -> the mean over room types of that room type's mean F1 at budget 0.2, and so on."""
    by_budget: dict[float, list[RoomScores]] = defaultdict(list)
    for r in rooms:
        by_budget[r.budget].append(r)
    scores: dict[str, float] = {}
    for budget, rows in sorted(by_budget.items()):
        for metric in METRICS:
            attribute = "mean_interactions" if metric == "interactions" else metric
            scores[column(metric, budget)] = round(float(np.mean([getattr(r, attribute) for r in rows])), 6)
    return scores
