"""Joint reasoning about one-to-one bindings (the `joint` posterior, Ours-Joint in the tables).

SR-Posterior-Net predicts every entry of the graph on its own, so one observed binding says nothing
about the others: after "remote A turns on TV 1 and not TV 2", the look-alike remote B keeps its even
odds on both TVs. This module adds the structure a binding has, without knowing any category:

- *Evidence of a binding.* Touching trigger i reveals its row. If among the responders i's prior
  rated alike (each at least ``ratio`` times the best-rated responder i turned out to drive, and at
  least ``candidate``) some changed and some did not, i is bound to the ones that changed: look-alike
  responders, one of them taken. A row that changes all its look-alike candidates (any knife slices
  any bread) or none of them is no such evidence, and nothing is changed for it.
- *Exclusivity factors on the columns* of those responders, over the unobserved triggers that could
  drive them (prior >= ``candidate``): a responder i took keeps no other driver; a responder i passed
  over keeps the expected number of drivers the prior gave its column (capped at one), now shared by
  the remaining candidates in proportion to their belief.
- *A row cap*: a remaining trigger drives no more of those responders, in expectation, than its prior
  row gave them (so two TVs left for one remote split it, not double it).

The factors are solved by a few rounds of alternating column and row scaling (message passing on
the exclusivity factors), and ``strength`` blends the result with the network's posterior (0: the
paper's posterior; chosen on validation scenes). Observed rows are never changed. Pure numpy.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

CANDIDATE = 0.1  # a prior belief below this is not a candidate binding
RATIO = 0.5  # responders rated within this factor of the best hit are look-alikes
ROUNDS = 3


def bound_columns(
    prior: np.ndarray, observed: Mapping[int, np.ndarray], *, candidate: float = CANDIDATE, ratio: float = RATIO
) -> tuple[set[int], set[int]]:
    """(taken, passed): responders an observed trigger was bound to, and its look-alike candidates
    that it did not drive, over all observed rows that show a binding."""
    taken: set[int] = set()
    passed: set[int] = set()
    for i, row in observed.items():
        p = np.array(prior[i], dtype=np.float64)
        p[i] = 0.0
        changed = np.asarray(row) > 0.5
        if not changed.any():
            continue
        best = float(p[changed].max())
        if best < candidate:
            continue
        alike = p >= max(candidate, ratio * best)
        hits, misses = alike & changed, alike & ~changed
        if hits.any() and misses.any():
            taken.update(int(j) for j in np.flatnonzero(hits))
            passed.update(int(j) for j in np.flatnonzero(misses))
    return taken, passed - taken


def joint_posterior(
    prior: np.ndarray,
    belief: np.ndarray,
    observed: Mapping[int, np.ndarray],
    *,
    strength: float = 1.0,
    candidate: float = CANDIDATE,
    ratio: float = RATIO,
    rounds: int = ROUNDS,
) -> np.ndarray:
    """The belief [N, N] after the exclusivity factors of the bindings ``observed`` shows.

    prior: the scene prior R^s [N, N] (what each trigger was thought to drive before any touch);
    belief: the posterior [N, N] with the observed rows written; observed: {i: row [N] 0/1}.
    Returns a float32 copy; rows in ``observed`` are as observed."""
    if not 0.0 <= strength <= 1.0:
        raise ValueError(f"strength must be in [0, 1], got {strength}")
    prior = np.asarray(prior, dtype=np.float64)
    out = np.array(belief, dtype=np.float64, copy=True)
    n = out.shape[0]
    taken, passed = bound_columns(prior, observed, candidate=candidate, ratio=ratio)
    if strength == 0.0 or not (taken or passed):
        return out.astype(np.float32)
    free = np.ones(n, dtype=bool)
    free[list(observed)] = False
    cols = sorted(taken | passed)
    # the unobserved triggers that could drive each bound column
    cand = free[:, None] & (prior[:, cols] >= candidate)
    cand[cols, np.arange(len(cols))] = False  # no self-relations
    joint = out[:, cols].copy()
    is_taken = np.array([j in taken for j in cols])
    joint[:, is_taken] = np.where(cand[:, is_taken], 0.0, joint[:, is_taken])
    target = np.minimum(1.0, prior[:, cols].sum(axis=0) - np.diag(prior[:, cols][cols]))
    row_cap = np.where(cand, prior[:, cols], 0.0).sum(axis=1)
    for _ in range(rounds):
        # columns a trigger passed over: the prior's expected drivers, shared by the candidates left
        mass = np.where(cand, joint, 0.0).sum(axis=0)
        scale = np.where((~is_taken) & (mass > 0), target / np.maximum(mass, 1e-12), 1.0)
        joint = np.where(cand, np.minimum(1.0, joint * scale), joint)
        # rows: no more of these responders than the prior row gave them
        rows = np.where(cand, joint, 0.0).sum(axis=1)
        shrink = np.where(rows > row_cap, row_cap / np.maximum(rows, 1e-12), 1.0)
        joint = np.where(cand, joint * shrink[:, None], joint)
    out[:, cols] = np.where(cand, (1.0 - strength) * out[:, cols] + strength * joint, out[:, cols])
    for i, row in observed.items():
        out[i] = np.asarray(row, dtype=np.float64)
    return out.astype(np.float32)
