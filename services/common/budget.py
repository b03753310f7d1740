"""The interaction budget, defined once for the whole system (the paper's release computed a "10%"
budget as ``int((N + 1) * p) + 1``; see docs/reference.md, Budget rule). Every service and baseline calls this."""

from __future__ import annotations

import math

DEFAULT_BUDGET_FRACTION = 0.1
"""The one default budget of the system, when a caller names none: 10% of the scene's objects (the
paper's usual budget), for env episodes, robot sessions, the gym env and ``ifr demo`` alike."""


def release_budget(num_objects: int, fraction: float) -> int:
    """The paper's release's budget for a fraction: ``int((N + 1) * p) + 1``, capped at N (docs/reference.md,
    Budget rule). Not this system's rule: only the evaluation's comparison of the two rules plays it."""
    return min(num_objects, int((num_objects + 1) * fraction) + 1)


def interaction_budget(num_objects: int, *, count: int | None = None, fraction: float | None = None) -> int:
    """How many interactions an episode on a scene of ``num_objects`` objects may spend.

    At most one of ``count`` (an absolute number, capped at ``num_objects``) or ``fraction`` (of the
    scene's objects, in (0, 1]) is given. A fraction rounds DOWN, with a floor of one interaction:
    ``max(1, floor(fraction * num_objects))`` (a tiny epsilon keeps 0.1 * 30 = 3, not 2.999...).
    Neither given means ``DEFAULT_BUDGET_FRACTION``.
    """
    if num_objects < 1:
        raise ValueError("a scene has at least one object")
    if count is not None and fraction is not None:
        raise ValueError("give at most one of count or fraction")
    if count is None and fraction is None:
        fraction = DEFAULT_BUDGET_FRACTION
    if count is not None:
        if count < 0:
            raise ValueError("count must be >= 0")
        return min(count, num_objects)
    assert fraction is not None
    if not 0.0 < fraction <= 1.0:
        raise ValueError("fraction must be in (0, 1]")
    return max(1, math.floor(fraction * num_objects + 1e-9))
