"""Validation F1 of a model version on held-out training-split scenes: the paper's test-time rule
(``services.common.adaptation.decide``) at a fixed budget (the paper's F1 at 20 %), rows read from the
ground truth (the orchestrator holds
an evaluator token), scored with ``services.common.scoring`` over all N x N entries, averaged over scenes.
It spends no env budget: ground truth answers what an interaction would reveal."""

from __future__ import annotations

import numpy as np

from services.common.adaptation import decide, final_graph
from services.common.budget import interaction_budget
from services.common.clients.env import AsyncEnvClient
from services.common.clients.model import AsyncModelClient
from services.common.scoring import score_graph


async def scene_scores(
    env: AsyncEnvClient, model: AsyncModelClient, scene_id: str, version: str, budget_fraction: float
) -> tuple[float, float]:
    truth = np.asarray((await env.ground_truth(scene_id)).adjacency, dtype=bool)
    budget = interaction_budget(truth.shape[0], fraction=budget_fraction)
    observed: dict[int, list[int]] = {}
    while True:
        answer = await model.posterior(scene_id=scene_id, observed=observed, model_version=version)
        belief = np.asarray(answer.posterior)
        # the paper's headline setting: a fixed budget (stop_threshold 0 never stops early)
        decision = decide(belief, observed.keys(), budget_left=budget - len(observed), stop_threshold=0.0)
        if decision.next_object is None:
            break
        observed[decision.next_object] = [int(j) for j in np.flatnonzero(truth[decision.next_object])]
    scores = score_graph(final_graph(belief), truth)
    return scores.f1, scores.mcc


async def validation_scores(
    env: AsyncEnvClient, model: AsyncModelClient, scene_ids: list[str], version: str, budget_fraction: float
) -> tuple[float, float]:
    """(mean F1, mean MCC) over ``scene_ids``."""
    pairs = [await scene_scores(env, model, s, version, budget_fraction) for s in scene_ids]
    return float(np.mean([p[0] for p in pairs])), float(np.mean([p[1] for p in pairs]))
