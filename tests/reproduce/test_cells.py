"""Saved cells: every budget its own file, a partial cell resumed scene by scene, a torn line dropped;
a cell's provenance kept, and compared on what changes its meaning (not the commit)."""

from __future__ import annotations

import json
from pathlib import Path

from services.reproduce.cells import Cell, CellStore
from services.reproduce.episode import SceneResult, StepScore
from services.reproduce.methods import BY_NAME
from services.reproduce.provenance import CellProvenance, differences, method_config, summary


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


def test_a_cell_keeps_its_provenance_and_an_older_cell_has_none(tmp_path: Path) -> None:
    store = CellStore(tmp_path)
    cell = Cell("main", "Random", "bathroom", "bathroom", 0, "0.2")
    made = CellProvenance(
        run_id="r1",
        command="ifr reproduce",
        commit="abc",
        dirty=False,
        allow_dirty=False,
        benchmark_version="v2",
        benchmark_seed=0,
        preset="cpu",
        training_schedule={"loops": 5, "interactions_per_loop": 1000, "ie_epochs": 6},
        method=method_config(BY_NAME["Random"]),
        model_versions=[],
        seed=0,
    )
    store.finish(cell, [result("a")], model_version=None, trained=None, provenance=made)
    again = store.finished(cell)
    assert again is not None and again.provenance == made
    other = made.model_copy(update={"preset": "paper", "commit": "def", "method": {**made.method, "tau": 0.5}})
    assert differences(made, other) == ["preset: 'cpu' vs 'paper'", "method tau: 0.9 vs 0.5"]  # not the commit

    older = json.loads(store.path(cell).read_text())
    del older["provenance"]
    store.path(cell).write_text(json.dumps(older))
    assert store.finished(cell) is not None and store.finished(cell).provenance is None  # type: ignore[union-attr]
    assert summary(r.provenance for r in store.records()) == {
        "code_versions": {"unknown": 1},
        "benchmark_versions": {"unknown": 1},
        "presets": {"unknown": 1},
    }
