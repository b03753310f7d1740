"""One test scene played by one method through a real env-service episode: the env enforces the
budget and reveals rows, the method's beliefs update, the graph is scored after every interaction.

The result keeps everything the tables and plots need (per-step scores, kind and geometry counts,
reliability bins, touched categories), so a saved cell never has to be replayed.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from services.common.budget import release_budget
from services.common.clients.env import EnvClient
from services.common.clients.episode import Observed, SyncEpisodeSession, play_sync
from services.common.scoring import score_graph
from services.reproduce.beliefs import Beliefs
from services.reproduce.methods import Method, pick
from services.reproduce.metrics import apply_temperature, kind_masks, masked_counts, reliability_counts
from services.reproduce.truth import SceneTruth

BudgetMode = Literal["0.1", "0.2", "stop"]
BUDGET_MODES: tuple[BudgetMode, ...] = ("0.1", "0.2", "stop")
MAX_SAVED_EDGES = 2000


class StepScore(BaseModel):
    interactions: int
    precision: float
    recall: float
    f1: float
    mcc: float


class SceneResult(BaseModel):
    scene_id: str
    num_objects: int
    budget: int = Field(description="interactions the episode allowed (env service's count)")
    touched: list[int]
    touched_categories: list[str]
    stop_reason: str
    steps: list[StepScore] = Field(description="scores after 0, 1, ... interactions (0 = the prior)")
    kinds: dict[str, dict[str, int]]
    geometry: dict[str, dict[str, int]]
    reliability: dict[str, dict[str, list]] = Field(description="prior / posterior bins (unobserved rows)")
    edges: dict[str, list[list[int]]] = Field(default_factory=dict, description="prior / final graph, ground truth")
    centres: list[list[float]] = Field(default_factory=list, description="object centres (kept with edges)")
    categories: list[str] = Field(default_factory=list, description="every object's category (kept with edges)")

    @property
    def final(self) -> StepScore:
        return self.steps[-1]


def graph_of(method: Method, belief: np.ndarray) -> np.ndarray:
    return np.asarray(belief) > method.tau


def _decision_view(method: Method, belief: np.ndarray) -> np.ndarray:
    return belief if method.temperature is None else apply_temperature(belief, method.temperature)


def _step(method: Method, belief: np.ndarray, truth: SceneTruth, t: int) -> StepScore:
    s = score_graph(graph_of(method, belief), truth.adjacency)
    return StepScore(interactions=t, precision=s.precision, recall=s.recall, f1=s.f1, mcc=s.mcc)


def _edges(graph: np.ndarray) -> list[list[int]]:
    return [[int(i), int(j)] for i, j in np.argwhere(graph)[:MAX_SAVED_EDGES]]


def play_scene(
    method: Method,
    beliefs: Beliefs,
    env: EnvClient,
    truth: SceneTruth,
    mode: BudgetMode,
    rng: np.random.Generator,
    *,
    keep_edges: bool = False,
) -> SceneResult:
    fraction = 1.0 if mode == "stop" else float(mode)
    count = release_budget(truth.num_objects, fraction) if method.budget_rule == "release" else None
    opened = SyncEpisodeSession.open(env, truth.scene_id, budget=count, budget_fraction=None if count else fraction)
    with opened as session:
        prior = _decision_view(method, beliefs.prior(truth.scene_id, truth.num_objects))
        belief = [prior]
        steps = [_step(method, prior, truth, 0)]

        def choose(session: SyncEpisodeSession) -> int | None:
            return pick(method, belief[-1], session.observed.keys(), rng, stop_when_confident=mode == "stop")

        def on_step(_: int, __: list[int]) -> None:
            belief.append(_decision_view(method, beliefs.update(truth.scene_id, session.observed, truth.num_objects)))
            steps.append(_step(method, belief[-1], truth, len(session.observed)))

        ended = play_sync(session, choose, on_step)
    reason = {"stopped": "no_interaction" if method.picker == "none" else "confident"}.get(ended, ended)
    observed, episode = session.observed, session.episode
    result = _result(method, truth, episode.budget, observed, prior, belief[-1], steps, reason, keep_edges)
    if keep_edges:
        centres = np.asarray(env.get_scene(truth.scene_id).centres, dtype=float)
        result = result.model_copy(update={"centres": centres.round(3).tolist(), "categories": truth.categories})
    return result


def _result(
    method: Method,
    truth: SceneTruth,
    budget: int,
    observed: Observed,
    prior: np.ndarray,
    belief: np.ndarray,
    steps: list[StepScore],
    reason: str,
    keep_edges: bool,
) -> SceneResult:
    n = truth.num_objects
    final = graph_of(method, belief)
    unobserved = np.ones((n, n), dtype=bool)
    unobserved[list(observed)] = False
    kinds = {k: masked_counts(final, truth.adjacency, m) for k, m in kind_masks(truth.kinds, n).items()}
    geometry = {g: masked_counts(final, truth.adjacency, m) for g, m in truth.geometry_masks().items()}
    reliability = {
        "prior": reliability_counts(prior, truth.adjacency),
        "posterior": reliability_counts(belief, truth.adjacency, unobserved),
    }
    edges = {}
    if keep_edges:
        edges = {"prior": _edges(graph_of(method, prior)), "final": _edges(final), "truth": _edges(truth.adjacency)}
    return SceneResult(
        scene_id=truth.scene_id,
        num_objects=n,
        budget=budget,
        touched=list(observed),
        touched_categories=[truth.categories[i] for i in observed],
        stop_reason=reason,
        steps=steps,
        kinds=kinds,
        geometry=geometry,
        reliability=reliability,
        edges=edges,
    )
