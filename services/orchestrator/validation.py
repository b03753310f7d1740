"""Validation F1 of a model version on held-out training-split scenes: the paper's test-time rule
(``services.common.adaptation.decide``) at a fixed budget (the paper's F1 at 20 %), played through env
episodes like any other loop (env grants the budget and reveals the rows), scored against the ground
truth (the orchestrator holds an evaluator token) with ``services.common.scoring`` over all N x N
entries, averaged over scenes. The episodes name no replay stream: validation never becomes training data."""

from __future__ import annotations

import numpy as np

from services.common.adaptation import decide, final_graph
from services.common.clients.env import AsyncEnvClient
from services.common.clients.episode import Choice, EpisodeSession, play
from services.common.clients.model import AsyncModelClient
from services.common.scoring import score_graph


async def scene_scores(
    env: AsyncEnvClient, model: AsyncModelClient, scene_id: str, version: str, budget_fraction: float
) -> tuple[float, float]:
    truth = np.asarray((await env.ground_truth(scene_id)).adjacency, dtype=bool)
    beliefs: list[np.ndarray] = []

    async def pick(session: EpisodeSession) -> Choice:
        answer = await model.posterior(scene_id=scene_id, observed=session.observed, model_version=version)
        beliefs.append(np.asarray(answer.posterior))
        # the paper's headline setting: a fixed budget (stop_threshold 0 never stops early)
        decision = decide(beliefs[-1], session.observed.keys(), budget_left=session.budget_left, stop_threshold=0.0)
        return decision.next_object

    async with await EpisodeSession.open(env, scene_id, budget_fraction=budget_fraction) as session:
        await play(session, pick)
        if session.end_reason() is not None:  # the last row is in: the belief after it
            answer = await model.posterior(scene_id=scene_id, observed=session.observed, model_version=version)
            beliefs.append(np.asarray(answer.posterior))
    scores = score_graph(final_graph(beliefs[-1]), truth)
    return scores.f1, scores.mcc


async def validation_scores(
    env: AsyncEnvClient, model: AsyncModelClient, scene_ids: list[str], version: str, budget_fraction: float
) -> tuple[float, float]:
    """(mean F1, mean MCC) over ``scene_ids``."""
    pairs = [await scene_scores(env, model, s, version, budget_fraction) for s in scene_ids]
    return float(np.mean([p[0] for p in pairs])), float(np.mean([p[1] for p in pairs]))
