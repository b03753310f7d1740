import numpy as np

from services.common.adaptation import decide, final_graph, uncertainty, write_observations


def test_picks_the_most_uncertain_untouched_object() -> None:
    belief = np.array([[0.0, 0.45, 0.0], [0.9, 0.0, 0.3], [0.02, 0.0, 0.01]], np.float32)
    assert np.allclose(uncertainty(belief), [0.45, 0.3, 0.02], atol=1e-6)
    assert decide(belief, touched=[]).next_object == 0
    assert decide(belief, touched=[0]).next_object == 1


def test_stops_when_every_entry_is_certain_enough() -> None:
    belief = np.array([[0.99, 0.01], [0.03, 0.97]], np.float32)
    d = decide(belief, touched=[])
    assert d.stop and d.reason == "confident" and d.next_object is None


def test_observed_rows_are_certain_so_touching_everything_stops() -> None:
    belief = write_observations(np.full((2, 2), 0.5, np.float32), {0: np.array([1, 0]), 1: np.array([0, 0])})
    assert decide(belief, touched=[0, 1]).reason == "all_touched"
    assert np.array_equal(final_graph(belief), [[True, False], [False, False]])


def test_budget_spent_stops_even_when_uncertain() -> None:
    d = decide(np.full((3, 3), 0.5, np.float32), touched=[], budget_left=0)
    assert d.stop and d.reason == "budget_spent"
