"""The joint posterior on hand-made scenes whose answers are worked out by hand."""

import numpy as np
import pytest

from services.common.joint import bound_columns, joint_posterior

# objects: 0, 1 look-alike remotes; 2, 3 look-alike TVs; 4 a lamp and 5 its switch
REMOTES, TVS, LAMP, SWITCH = (0, 1), (2, 3), 4, 5


def remotes_and_tvs() -> np.ndarray:
    prior = np.full((6, 6), 0.01)
    np.fill_diagonal(prior, 0.0)
    for r in REMOTES:
        for t in TVS:
            prior[r, t] = 0.5  # the geometry cannot tell which remote drives which TV
    prior[SWITCH, LAMP] = 0.9
    return prior


def row(n: int, *changed: int) -> np.ndarray:
    out = np.zeros(n)
    out[list(changed)] = 1.0
    return out


def test_a_binding_seen_moves_the_look_alike_to_the_other_tv():
    """Remote 0 turns on TV 2 and not TV 3: TV 2 has its driver, so remote 1 drives TV 3 (by hand:
    column 2 loses remote 1; column 3's expected drivers 0.5 + 0.5 = 1 now rest on remote 1 alone)."""
    prior = remotes_and_tvs()
    observed = {0: row(6, 2)}
    belief = prior.copy()
    belief[0] = observed[0]
    joint = joint_posterior(prior, belief, observed)
    assert joint[1, 2] == pytest.approx(0.0)
    assert joint[1, 3] == pytest.approx(1.0)
    np.testing.assert_array_equal(joint[0], observed[0])  # the observed row is as observed
    assert joint[SWITCH, LAMP] == pytest.approx(0.9)  # unrelated objects keep their belief
    assert joint[1, LAMP] == pytest.approx(0.01)
    half = joint_posterior(prior, belief, observed, strength=0.5)
    assert half[1, 2] == pytest.approx(0.25) and half[1, 3] == pytest.approx(0.75)


def test_a_row_that_changes_every_look_alike_is_no_binding():
    """Knife 0 slices both breads (any knife slices any bread): nothing is exclusive, nothing moves."""
    prior = remotes_and_tvs()
    observed = {0: row(6, 2, 3)}
    belief = prior.copy()
    belief[0] = observed[0]
    assert bound_columns(prior, observed) == (set(), set())
    np.testing.assert_allclose(joint_posterior(prior, belief, observed), belief.astype(np.float32))


def test_two_tvs_left_for_one_remote_are_split_not_doubled():
    """Two remotes, three TVs, every prior 1/3: remote 0 takes TV 2; remote 1's row may drive no more
    TVs than its prior gave (1/3 + 1/3 + 1/3 = 1), so TVs 3 and 4 get 1/2 each (columns 3 and 4 keep
    their 2/3 of expected drivers until the row cap halves 2/3 + 2/3 down to 1)."""
    prior = np.full((5, 5), 0.01)
    prior[:2, 2:] = 1 / 3
    observed = {0: row(5, 2)}
    belief = prior.copy()
    belief[0] = observed[0]
    joint = joint_posterior(prior, belief, observed)
    np.testing.assert_allclose(joint[1, 2:], [0.0, 0.5, 0.5], atol=1e-6)


def test_strength_zero_is_the_networks_posterior_and_bad_strength_is_refused():
    prior = remotes_and_tvs()
    observed = {0: row(6, 2)}
    belief = prior.copy()
    belief[0] = observed[0]
    np.testing.assert_array_equal(joint_posterior(prior, belief, observed, strength=0.0), belief.astype(np.float32))
    with pytest.raises(ValueError, match="strength"):
        joint_posterior(prior, belief, observed, strength=1.5)
