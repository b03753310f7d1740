"""The methods of the main table, each a picker (which object to touch next) and a belief (what the
graph is thought to be before and after each observation), plus the training it needs.

Pickers are pure numpy over the current belief. The paper's rule is ``services.common.adaptation``;
ours is the expected information gain of touching an object under the factorised belief. Nothing here
does I/O: beliefs come from ``beliefs.py``, interactions from the env service in ``episode.py``.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from typing import Literal

import numpy as np

from services.common.adaptation import STOP_THRESHOLD, decide, information_gain

Picker = Literal["uncertainty", "information_gain", "random", "interactiveness", "none"]
BeliefKind = Literal["posterior", "binary_prior", "observed_only", "interaction_exploration"]
Training = Literal["final", "random_explore", "no_binary_prior", "interaction_exploration"]
PRIOR_THRESHOLD = 0.5  # Ours-PriorOnly thresholds R^s at 0.5 (docs/reference.md, Baselines and the paper's figures)


@dataclass(frozen=True)
class Method:
    """One row family of the main table.

    training: which trained networks the method needs (None: none); methods sharing a training reuse
    the same model version (RandomAdapt, PriorOnly, NoScenePrior and our rule reuse Ours-Final's).
    edge_init: an edge initialisation sent with every model request instead of the version's own.
    tau: the final graph is belief > tau. temperature: decisions read sigmoid(logit(r) / T).
    stops: has the uncertainty-stop mode (a picker that can tell when it is confident).
    paper: one of the paper's methods, so part of its claim (bar.py); False for ours beyond it.
    budget_rule: how a fraction becomes a number of interactions (``services.common.budget``).
    """

    name: str
    picker: Picker
    belief: BeliefKind
    training: Training | None
    tau: float = 0.9
    edge_init: dict[str, object] | None = None
    temperature: float | None = None
    stops: bool = True
    note: str = ""
    paper: bool = True
    budget_rule: Literal["floor", "release"] = "floor"  # this system's budget, or the paper's release's


OURS = Method("Ours-Final", "uncertainty", "posterior", "final", note="paper's uncertainty rule")
METHODS: tuple[Method, ...] = (
    Method("Random", "random", "observed_only", None, stops=False, note="random picks, only observed rows"),
    Method(
        "Abla-NoBinaryPrior",
        "uncertainty",
        "posterior",
        "no_binary_prior",
        edge_init={"mode": "all_ones"},
        note="SR edges start at 1",
    ),
    Method("Abla-NoScenePrior", "uncertainty", "binary_prior", "final", note="R^b as the prior, rows written in"),
    Method("Abla-RandomExplore", "uncertainty", "posterior", "random_explore", note="random exploration in training"),
    Method("Abla-RandomAdapt", "random", "posterior", "final", stops=False, note="random picks at test time"),
    Method(
        "Ours-PriorOnly",
        "none",
        "posterior",
        "final",
        tau=PRIOR_THRESHOLD,
        stops=False,
        note="R^s > 0.5, no interaction",
    ),
    Method(
        "Interaction-Exploration",
        "interactiveness",
        "interaction_exploration",
        "interaction_exploration",
        tau=PRIOR_THRESHOLD,
        stops=False,
        note="PointNet++ + MLP per-object change sets",
    ),
    OURS,
    Method(
        "Ours-InfoGain",
        "information_gain",
        "posterior",
        "final",
        note="our rule: expected information gain",
        paper=False,
    ),
)
BY_NAME = {m.name: m for m in METHODS}


def pick(
    method: Method,
    belief: np.ndarray,
    touched: Collection[int],
    rng: np.random.Generator,
    *,
    stop_when_confident: bool,
) -> int | None:
    """The next object to touch, or None to stop. At a fixed budget the budget is spent (no early
    stop); in the uncertainty-stop mode a method stops when the paper's rule says it is confident."""
    n = belief.shape[0]
    untouched = np.array([i for i in range(n) if i not in set(touched)], dtype=int)
    if method.picker == "none" or untouched.size == 0:
        return None
    threshold = STOP_THRESHOLD if stop_when_confident else 0.0
    if stop_when_confident and decide(belief, touched, stop_threshold=threshold).stop:
        return None
    if method.picker == "uncertainty":
        return decide(belief, touched, stop_threshold=threshold).next_object
    if method.picker == "random":
        return int(rng.choice(untouched))
    score = information_gain(belief) if method.picker == "information_gain" else np.asarray(belief).max(axis=1)
    return int(untouched[int(np.argmax(score[untouched]))])
