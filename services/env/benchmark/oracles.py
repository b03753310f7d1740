"""Two reference oracles that say how much of the benchmark category knowledge alone solves.

- The CATEGORY oracle knows every object's category but not the layout: it predicts every pair its
  categories' grammar rows allow (a self row on the diagonal). Its recall is 1 by construction, so
  its precision measures how much the layout (not the category) decides.
- The INTERACTION oracle also observes the full rows of the best ``budget`` objects (the budget of
  services/common/budget.py; the triggers with the most ambiguous candidates first) and predicts
  category-level everywhere else. The gap between the two is what interaction can close.
Both read ground truth only (categories and relations); they are yardsticks, never a participant.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

from services.common.budget import interaction_budget
from services.common.scoring import score_graph
from services.env.benchmark.grammar import GRAMMAR

INTERACTION_FRACTION = 0.2


@cache
def _allowed() -> frozenset[tuple[str, str]]:
    return frozenset((row.trigger, row.responder) for row in GRAMMAR)


def category_prediction(categories: Sequence[str]) -> np.ndarray:
    """bool [N, N]: every pair (i, j) with a grammar row cat(i) -> cat(j); self rows only on i == j."""
    allowed = _allowed()
    n = len(categories)
    pred = np.zeros((n, n), dtype=bool)
    for i, ci in enumerate(categories):
        for j, cj in enumerate(categories):
            if (ci, cj) in allowed and (i == j) == (ci == cj):
                pred[i, j] = True
    return pred


def ambiguous_candidates(category_pred: np.ndarray) -> np.ndarray:
    """int [N]: off-diagonal candidates in each object's category-level row (what acting reveals)."""
    off = category_pred & ~np.eye(len(category_pred), dtype=bool)
    return off.sum(axis=1)


def interaction_prediction(
    categories: Sequence[str], truth: np.ndarray, fraction: float = INTERACTION_FRACTION
) -> np.ndarray:
    """The category prediction with the true rows of the ``budget`` most ambiguous triggers."""
    pred = category_prediction(categories)
    budget = interaction_budget(len(categories), fraction=fraction)
    ambiguity = ambiguous_candidates(pred)
    order = np.lexsort((np.arange(len(categories)), -ambiguity))  # most candidates first, then by id
    observed = [int(i) for i in order[:budget] if ambiguity[i] > 0]
    pred[observed] = truth[observed]
    return pred


def truth_matrix(n: int, relations: Sequence[tuple[int, int, str]]) -> np.ndarray:
    adj = np.zeros((n, n), dtype=bool)
    for t, r, _ in relations:
        adj[t, r] = True
    return adj


def oracle_f1(categories: Sequence[str], relations: Sequence[tuple[int, int, str]]) -> tuple[float, float]:
    """(category oracle F1, interaction oracle F1) of one scene, from its ground truth."""
    truth = truth_matrix(len(categories), relations)
    category = score_graph(category_prediction(categories), truth).f1
    interaction = score_graph(interaction_prediction(categories, truth), truth).f1
    return category, interaction
