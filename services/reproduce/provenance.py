"""What made a cell, and the record of every ``ifr reproduce`` invocation.

A finished cell carries the provenance of the run that played it (``CellProvenance``): the code's commit
and whether its tree was dirty (and allowed to be), the benchmark env served, the net preset and training
schedule, the method's configuration, the model versions it played, its seed and the command. A cell is
reused by a later run only if the fields that change what a cell means (``COMPARED``) agree; the commit is
recorded and reported, not compared, so a resume at a later commit keeps its finished cells.

Cells written before cells carried provenance have none: they are reused and reported as "unknown".

Every invocation appends an entry to ``runs`` in ``<out>/reproduce.json`` when it starts (so an
interrupted or refused run is recorded too) and completes it when it ends; entries are appended and
updated under a lock on the output directory, so concurrent invocations never drop each other's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import secrets
import subprocess
import tempfile
import time
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from services.reproduce.methods import Method

CODE_ROOT = Path(__file__).resolve().parents[2]  # the checkout this code runs from
CODE_PATHS = ("services", "pyproject.toml")  # what runs; results/ and docs/ do not count
UNKNOWN = "unknown"
COMPARED = ("benchmark_version", "benchmark_seed", "preset", "training_schedule", "method")
METHOD_FIELDS = ("name", "picker", "belief", "training", "tau", "edge_init", "temperature", "stops")


@dataclass(frozen=True)
class CodeVersion:
    commit: str | None  # None: not a git checkout
    dirty: bool | None  # tracked files under CODE_PATHS differ from the commit

    @property
    def label(self) -> str:
        if self.commit is None:
            return "unknown (not a git checkout)"
        return self.commit + ("-dirty" if self.dirty else "")


def code_version(root: Path | None = None) -> CodeVersion:
    """The commit of the checkout the code runs from, and whether the code that runs (tracked files of
    services/ and pyproject.toml) differs from it; results and docs do not count, since a reproduce
    writes results/ itself, and untracked files do not either."""
    where = str(root or CODE_ROOT)
    try:
        head = subprocess.run(
            ["git", "-C", where, "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", where, "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return CodeVersion(None, None)
    return CodeVersion(head, bool(status))


def method_config(method: Method) -> dict[str, Any]:
    """The fields of a method that change what its cells mean (not its note)."""
    data = dataclasses.asdict(method)
    config = {k: data[k] for k in METHOD_FIELDS}
    if method.budget_rule != "floor":  # recorded only where set: cells saved before it meant "floor"
        config["budget_rule"] = method.budget_rule
    return config


class CellProvenance(BaseModel):
    run_id: str
    command: str
    commit: str | None
    dirty: bool | None
    allow_dirty: bool
    benchmark_version: str | None
    benchmark_seed: int | None
    preset: str
    training_schedule: dict[str, int]
    method: dict[str, Any]
    model_versions: list[str]
    seed: int
    # a cell finished by a later run than the one that played its first scenes: that run's
    # run_id, command, commit and dirty flag
    resumed_from: dict[str, Any] | None = None

    @property
    def code(self) -> str:
        return CodeVersion(self.commit, self.dirty).label


@dataclass(frozen=True)
class RunContext:
    """The provenance one invocation gives every cell it plays."""

    run_id: str
    command: str
    code: CodeVersion
    allow_dirty: bool
    preset: str
    training_schedule: dict[str, int]
    benchmark_version: str | None = None
    benchmark_seed: int | None = None

    def cell(self, method: Method, model_versions: list[str], seed: int) -> CellProvenance:
        return CellProvenance(
            run_id=self.run_id,
            command=self.command,
            commit=self.code.commit,
            dirty=self.code.dirty,
            allow_dirty=self.allow_dirty,
            benchmark_version=self.benchmark_version,
            benchmark_seed=self.benchmark_seed,
            preset=self.preset,
            training_schedule=self.training_schedule,
            method=method_config(method),
            model_versions=model_versions,
            seed=seed,
        )


def differences(old: CellProvenance, new: CellProvenance, fields: Iterable[str] = COMPARED) -> list[str]:
    """The compared fields where ``old`` (a saved cell) and ``new`` (this run) disagree, as
    ``field: old vs new``; inside the method's configuration, each differing key by itself."""
    out = []
    for name in fields:
        a, b = getattr(old, name), getattr(new, name)
        if name == "method" and isinstance(a, dict) and isinstance(b, dict):
            out += [f"method {k}: {a.get(k)!r} vs {b.get(k)!r}" for k in sorted({*a, *b}) if a.get(k) != b.get(k)]
        elif a != b:
            out.append(f"{name}: {a!r} vs {b!r}")
    return out


class ProvenanceMismatch(Exception):
    """Finished cells under the output directory were made with other settings than this run."""

    def __init__(self, out: Path, found: dict[str, list[str]]) -> None:
        self.found = found  # "field: old vs new" -> the cells (labels) that differ so
        lines = [
            f"{len(set().union(*found.values()))} finished cells under {out / 'cells'} were made with other "
            "settings than this run, and ifr reproduce does not combine them (saved cell vs this run):"
        ]
        for what, cells in sorted(found.items()):
            example = ", ".join(cells[:2]) + (f" and {len(cells) - 2} more" if len(cells) > 2 else "")
            lines.append(f"  {what} ({len(cells)} cells: {example})")
        lines.append(
            f"Start a fresh output directory for this run (--out with a new directory, e.g. --out "
            f"{out.name}-2), or rerun with the settings the saved cells were made with."
        )
        super().__init__("\n".join(lines))


def summary(provenances: Iterable[CellProvenance | None]) -> dict[str, dict[str, int]]:
    """How many cells came from each code version, benchmark version and preset ("unknown": cells
    saved without provenance)."""
    items = list(provenances)

    def count(value: Any) -> dict[str, int]:
        return dict(sorted(Counter(value(p) if p is not None else UNKNOWN for p in items).items()))

    return {
        "code_versions": count(lambda p: p.code),
        "benchmark_versions": count(lambda p: p.benchmark_version or UNKNOWN),
        "presets": count(lambda p: p.preset),
    }


def run_ids(provenances: Iterable[CellProvenance | None]) -> set[str]:
    """The runs that played scenes of these cells (the one that finished each, and the one that began it)."""
    out = set()
    for p in provenances:
        if p is not None:
            out.add(p.run_id)
            if p.resumed_from and p.resumed_from.get("run_id"):
                out.add(str(p.resumed_from["run_id"]))
    return out


# --- runs ------------------------------------------------------------------------------------------
def new_run_id(started_at: float) -> str:
    return time.strftime("%Y%m%dT%H%M%S", time.gmtime(started_at)) + "-" + secrets.token_hex(3)


class RunLog:
    """``runs`` of ``<out>/reproduce.json``: one entry per invocation, appended when it starts and
    completed when it ends. The rest of the file is the latest report's (``report.write_all``)."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.path = self.out / "reproduce.json"

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        self.out.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.out, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # releases the lock

    def _read(self) -> dict[str, Any]:
        if not self.path.exists():
            return {"runs": []}
        try:
            data = json.loads(self.path.read_text())
        except ValueError:
            data = {}
        if not data.get("runs"):  # written before `runs` existed: its last command is the one of its code version
            runs = [{"command": c, "code_version": None, "report_only": False} for c in data.get("commands", [])]
            if runs:
                runs[-1]["code_version"] = data.get("code_version")
            data["runs"] = runs
        return data

    def _write(self, data: dict[str, Any]) -> None:
        fd, tmp = tempfile.mkstemp(dir=self.out, prefix=".reproduce.json.", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(data, indent=2, allow_nan=True, default=str))  # as tables.write_json
        os.chmod(tmp, 0o644)
        os.replace(tmp, self.path)

    def runs(self) -> list[dict[str, Any]]:
        return list(self._read()["runs"])

    def start(self, entry: dict[str, Any]) -> list[dict[str, Any]]:
        """Append ``entry`` (it has a ``run_id``); returns every run so far."""
        with self.locked():
            data = self._read()
            data["runs"] = [*data["runs"], entry]
            data["commands"] = [r.get("command") for r in data["runs"]]
            self._write(data)
            return list(data["runs"])

    def update(self, run_id: str, **values: Any) -> list[dict[str, Any]]:
        """Complete this run's entry; returns every run so far (those of concurrent invocations too)."""
        with self.locked():
            data = self._read()
            for run in data["runs"]:
                if run.get("run_id") == run_id:
                    run.update(values)
            self._write(data)
            return list(data["runs"])

    def write_report(self, meta: dict[str, Any]) -> dict[str, Any]:
        """Write the report's ``reproduce.json`` with the runs on disk (not a copy read earlier, which
        would drop the runs of invocations that started since); returns what was written."""
        with self.locked():
            data = {**meta, "runs": self._read()["runs"]}
            data["commands"] = [r.get("command") for r in data["runs"]]
            self._write(data)
            return data
