"""Saved evaluation cells: one (table, method, training room, test set, seed, budget) played on its test
scenes. What makes ``ifr reproduce`` resumable.

Layout under ``<out>/cells/``: ``<table>/<method>/<train>__<test>/seed<k>/<budget>.json`` once the cell
is complete (written atomically), and ``...<budget>.partial.jsonl`` while it is being played, one scene
result per line, so an interrupted cell resumes at its next scene, with ``...<budget>.partial.provenance``
beside it (the provenance of the run that played its first scenes). A finished cell is never replayed;
it carries the provenance of the run that played it (``provenance.py``; None in cells saved before
cells recorded it).
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from pydantic import BaseModel, ValidationError

from services.reproduce.episode import SceneResult
from services.reproduce.provenance import CellProvenance

TABLES = ("main", "transfer", "edges", "calibrated", "budget_rule")


@dataclass(frozen=True)
class Cell:
    table: str
    method: str
    train_room: str
    test_set: str  # a room type or "ood"
    seed: int
    budget: str  # "0.1" | "0.2" | "stop"

    def label(self) -> str:
        where = self.test_set if self.train_room == self.test_set else f"{self.train_room}->{self.test_set}"
        return f"{self.table}:{self.method} {where} seed {self.seed} budget {self.budget}"


class CellRecord(BaseModel):
    table: str
    method: str
    train_room: str
    test_set: str
    seed: int
    budget: str
    model_version: str | None
    trained: bool | None
    temperature: float | None = None
    edge_init: dict | None = None
    scenes: list[SceneResult]
    finished_at: float
    provenance: CellProvenance | None = None  # None: saved before cells recorded it ("unknown")

    @property
    def cell(self) -> Cell:
        return Cell(self.table, self.method, self.train_room, self.test_set, self.seed, self.budget)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text)


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are meant to be read and committed
    os.replace(tmp, path)


class CellStore:
    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def _dir(self, cell: Cell) -> Path:
        return self.root / cell.table / _slug(cell.method) / f"{cell.train_room}__{cell.test_set}" / f"seed{cell.seed}"

    def path(self, cell: Cell) -> Path:
        return self._dir(cell) / f"{_slug(cell.budget)}.json"  # not with_suffix: "0.1" has a "suffix" of its own

    def partial_path(self, cell: Cell) -> Path:
        return self._dir(cell) / f"{_slug(cell.budget)}.partial.jsonl"

    def provenance_path(self, cell: Cell) -> Path:
        return self._dir(cell) / f"{_slug(cell.budget)}.partial.provenance"

    def finished(self, cell: Cell) -> CellRecord | None:
        path = self.path(cell)
        if not path.exists():
            return None
        try:
            return CellRecord.model_validate_json(path.read_text())
        except ValidationError:
            return None  # a file of an older layout: play the cell again

    def partial(self, cell: Cell) -> dict[str, SceneResult]:
        """Scene results saved so far (a torn last line from a crash is dropped)."""
        path = self.partial_path(cell)
        done: dict[str, SceneResult] = {}
        if path.exists():
            for line in path.read_text().splitlines():
                try:
                    result = SceneResult.model_validate_json(line)
                except ValidationError:
                    continue
                done[result.scene_id] = result
        return done

    def partial_provenance(self, cell: Cell) -> CellProvenance | None:
        """The provenance of the run that played a partial cell's first scenes (None: no partial
        cell, or one saved before partial cells recorded it)."""
        path = self.provenance_path(cell)
        if not path.exists() or not self.partial_path(cell).exists():
            return None
        try:
            return CellProvenance.model_validate_json(path.read_text())
        except ValidationError:
            return None

    def begin(self, cell: Cell, provenance: CellProvenance) -> None:
        """Record who plays a cell's first scenes (kept if a partial cell already names its run)."""
        if not self.partial_path(cell).exists():
            _atomic_write(self.provenance_path(cell), provenance.model_dump_json())

    def discard_partial(self, cell: Cell) -> None:
        self.partial_path(cell).unlink(missing_ok=True)
        self.provenance_path(cell).unlink(missing_ok=True)

    def append(self, cell: Cell, result: SceneResult) -> None:
        path = self.partial_path(cell)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a") as f:
            f.write(result.model_dump_json() + "\n")
            f.flush()
            os.fsync(f.fileno())

    def finish(self, cell: Cell, scenes: list[SceneResult], **meta: object) -> CellRecord:
        record = CellRecord(
            table=cell.table,
            method=cell.method,
            train_room=cell.train_room,
            test_set=cell.test_set,
            seed=cell.seed,
            budget=cell.budget,
            scenes=scenes,
            finished_at=time.time(),
            **meta,  # type: ignore[arg-type]
        )
        _atomic_write(self.path(cell), record.model_dump_json())
        self.discard_partial(cell)
        return record

    def records(self, table: str | None = None) -> list[CellRecord]:
        """Every finished cell (of one table), in a stable order."""
        base = self.root / table if table else self.root
        out = []
        for path in sorted(base.rglob("*.json")):
            try:
                out.append(CellRecord.model_validate_json(path.read_text()))
            except ValidationError:
                continue
        return out
