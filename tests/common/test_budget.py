import pytest

from services.common.budget import DEFAULT_BUDGET_FRACTION, interaction_budget


@pytest.mark.parametrize(
    ("n", "fraction", "expected"),
    [(30, 0.1, 3), (36, 0.2, 7), (69, 0.1, 6), (5, 0.1, 1), (10, 1.0, 10), (42, 0.2, 8)],
)
def test_fraction_rounds_down_with_a_floor_of_one(n: int, fraction: float, expected: int) -> None:
    assert interaction_budget(n, fraction=fraction) == expected


def test_count_is_capped_at_the_scene_size() -> None:
    assert interaction_budget(12, count=5) == 5
    assert interaction_budget(12, count=50) == 12
    assert interaction_budget(12, count=0) == 0


@pytest.mark.parametrize("kwargs", [{"count": 2, "fraction": 0.1}, {"fraction": 0.0}, {"fraction": 1.5},
                                    {"count": -1}])
def test_invalid_budgets_are_refused(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        interaction_budget(10, **kwargs)


def test_no_budget_named_is_the_one_default() -> None:
    assert DEFAULT_BUDGET_FRACTION == 0.1
    assert interaction_budget(30) == interaction_budget(30, fraction=0.1) == 3
