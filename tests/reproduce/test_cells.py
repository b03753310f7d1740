"""Saved cells: every budget its own file, a partial cell resumed scene by scene, a torn line dropped."""

from __future__ import annotations

from pathlib import Path

from services.reproduce.cells import Cell, CellStore
from services.reproduce.episode import SceneResult, StepScore


def result(scene_id: str) -> SceneResult:
    step = StepScore(interactions=0, precision=1.0, recall=0.5, f1=2 / 3, mcc=0.7)
    return SceneResult(
        scene_id=scene_id,
        num_objects=3,
        budget=1,
        touched=[0],
        touched_categories=["Faucet"],
        stop_reason="budget_spent",
        steps=[step],
        kinds={},
        geometry={},
        reliability={},
    )


def test_each_budget_has_its_own_file_and_partials_resume(tmp_path: Path) -> None:
    store = CellStore(tmp_path)
    cells = [Cell("main", "Ours-Final", "bathroom", "bathroom", 0, b) for b in ("0.1", "0.2", "stop")]
    assert len({store.path(c) for c in cells}) == 3 and len({store.partial_path(c) for c in cells}) == 3
    ten, twenty, _stop = cells
    store.append(ten, result("a"))
    store.append(ten, result("b"))
    with store.partial_path(ten).open("a") as f:
        f.write('{"scene_id": "c", "num_obj')  # a crash mid-write
    assert sorted(store.partial(ten)) == ["a", "b"] and store.partial(twenty) == {}
    record = store.finish(ten, [result("a"), result("b")], model_version="v1", trained=False)
    assert store.finished(twenty) is None and not store.partial_path(ten).exists()
    again = store.finished(ten)
    assert again == record and again.cell == ten
    assert [r.cell for r in store.records("main")] == [ten]
