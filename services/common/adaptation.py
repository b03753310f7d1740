"""Test-time fast-interactive adaptation: which object to touch next and when to stop (paper eq. 5-6).

Shared by the model service's robot sessions, the orchestrator's evaluation and remote evaluation, so
that "the paper's uncertainty rule" means one thing everywhere. Pure numpy: no network, no I/O.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from typing import Literal

import numpy as np

STOP_THRESHOLD = 0.05
DECISION_THRESHOLD = 0.9

StopReason = Literal["confident", "budget_spent", "all_touched"]
Rule = Literal["uncertainty", "information_gain"]
RULES: tuple[Rule, ...] = ("uncertainty", "information_gain")


@dataclass(frozen=True)
class Decision:
    """What to do next: touch ``next_object``, or stop (then ``next_object`` is None)."""

    next_object: int | None
    stop: bool
    reason: StopReason | None
    uncertainty: float  # max_j min(r_ij, 1 - r_ij) of the chosen object (or of the best left)


def uncertainty(belief: np.ndarray) -> np.ndarray:
    """Per-object uncertainty ``max_j min(r_ij, 1 - r_ij)``. belief: [N, N] -> [N]."""
    return np.minimum(belief, 1.0 - belief).max(axis=1)


def binary_entropy(p: np.ndarray) -> np.ndarray:
    q = np.clip(np.asarray(p, dtype=np.float64), 1e-12, 1 - 1e-12)
    return -(q * np.log2(q) + (1 - q) * np.log2(1 - q))


def information_gain(belief: np.ndarray) -> np.ndarray:
    """Expected information gain of touching each object, in bits: touching i reveals row i exactly,
    so under a belief that treats entries as independent Bernoullis the gain is the row's entropy
    sum_j H(r_ij). Unlike the paper's max_j min(r, 1 - r), it counts every uncertain entry of the row,
    so a trigger with many doubtful responders beats one with a single doubtful entry. [N, N] -> [N]."""
    return binary_entropy(belief).sum(axis=1)


def decide(
    belief: np.ndarray,
    touched: Collection[int],
    *,
    budget_left: int | None = None,
    stop_threshold: float = STOP_THRESHOLD,
    rule: Rule = "uncertainty",
) -> Decision:
    """argmax over untouched objects of the ``rule``'s score (the paper's uncertainty, or the expected
    information gain); stop when every uncertainty is below ``stop_threshold`` (the paper's stop rule,
    whichever rule picks; touched rows are observed, hence certain), when the budget is spent, or when
    nothing is left to touch. Ties go to the lowest index, so the rule is deterministic."""
    if belief.ndim != 2 or belief.shape[0] != belief.shape[1]:
        raise ValueError(f"belief must be square [N, N], got {belief.shape}")
    per_object = uncertainty(belief.astype(np.float64))
    candidates = np.ones(belief.shape[0], dtype=bool)
    candidates[list(touched)] = False
    if not candidates.any():
        return Decision(None, True, "all_touched", 0.0)
    masked = np.where(candidates, per_object, -np.inf)
    best = int(np.argmax(masked))
    best_u = float(masked[best])
    if best_u < stop_threshold:
        return Decision(None, True, "confident", best_u)
    if budget_left is not None and budget_left <= 0:
        return Decision(None, True, "budget_spent", best_u)
    if rule == "information_gain":
        gain = np.where(candidates, information_gain(belief), -np.inf)
        best = int(np.argmax(gain))
    return Decision(best, False, None, best_u)


def write_observations(belief: np.ndarray, observed: dict[int, np.ndarray]) -> np.ndarray:
    """The belief with each observed row replaced by its 0/1 observation (a copy)."""
    out = np.array(belief, dtype=np.float32, copy=True)
    for i, row in observed.items():
        out[i] = np.asarray(row, dtype=np.float32)
    return out


def final_graph(belief: np.ndarray, tau: float = DECISION_THRESHOLD) -> np.ndarray:
    """The predicted relation graph ``R > tau`` as a bool [N, N] adjacency."""
    return np.asarray(belief) > tau
