"""Cell provenance in `ifr reproduce`, in process (the CLI's own command function) against real service
processes: a cell records what made it, a matching one is reused, one made with another preset,
benchmark or method configuration is refused naming what differs, a dirty tree is refused unless
allowed (and then recorded), a saved model version missing from the model store is an error rather
than a retrain, and every invocation adds one entry to ``runs``.

The code's commit is read from a small git checkout of each test's own (``CODE_ROOT``), so whether
the tree is clean is the test's choice, not that of whoever shares the working copy."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import Result
from typer.testing import CliRunner

from services.cli.main import app
from services.common.clients.env import EnvClient
from services.reproduce import provenance
from services.reproduce.cells import Cell, CellStore
from services.reproduce.methods import BY_NAME
from services.reproduce.provenance import method_config

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "results" / "cells" / "main" / "Random" / "bathroom__bathroom" / "seed0"
TINY_SERVED = {"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": '{"n_points": 2048}'}
RANDOM = [
    "--room-type",
    "bathroom",
    "--methods",
    "Random",
    "--budgets",
    "0.2",
    "--max-scenes",
    "2",
    "--no-transfer",
    "--no-edge-ablation",
    "--no-calibration",
    "--bootstrap",
    "50",
]


def git(root: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, check=True).stdout.strip()


@pytest.fixture
def code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A clean git checkout standing for the code's (its services/ and pyproject.toml tracked)."""
    root = tmp_path / "code"
    (root / "services").mkdir(parents=True)
    (root / "services" / "module.py").write_text("X = 1\n")
    (root / "pyproject.toml").write_text("[project]\nname = 'code'\n")
    git(root, "init", "-q")
    git(root, "add", "services", "pyproject.toml")
    git(root, "-c", "user.name=test", "-c", "user.email=test@example.invalid", "commit", "-qm", "code")
    monkeypatch.setattr(provenance, "CODE_ROOT", root)
    return root


@pytest.fixture
def cli_env(auth_secret: str, tmp_path: Path) -> dict[str, str]:
    """What the command reads from the environment; no service unless a test adds one."""
    return {
        "IFR_AUTH_SECRET": auth_secret,
        "IFR_VAR_DIR": str(tmp_path / "var"),
        "IFR_ENV_URL": "http://127.0.0.1:9",
        "IFR_MODEL_URL": "http://127.0.0.1:9",
        "IFR_ORCH_URL": "http://127.0.0.1:9",  # nothing listens: a training attempt fails at once
    }


@pytest.fixture
def with_env(start_service, cli_env: dict[str, str]) -> dict[str, str]:  # noqa: ANN001
    return {**cli_env, "IFR_ENV_URL": start_service("env").url}


def reproduce(monkeypatch: pytest.MonkeyPatch, env: dict[str, str], out: Path, *args: str) -> Result:
    argv = ["ifr", "reproduce", "--out", str(out), *args]
    monkeypatch.setattr(sys, "argv", argv)  # the command line a cell records
    return CliRunner().invoke(app, argv[1:], env=env)


def runs(out: Path) -> list[dict]:
    return json.loads((out / "reproduce.json").read_text())["runs"]


def legacy_cells(out: Path) -> None:
    """Two committed cells of results/, saved before cells recorded their provenance."""
    target = out / "cells" / "main" / "Random" / "bathroom__bathroom" / "seed0"
    target.mkdir(parents=True)
    for name in ("0.1.json", "0.2.json"):
        shutil.copy(COMMITTED / name, target / name)


def test_a_cell_records_its_provenance_and_a_matching_one_is_reused(
    with_env: dict[str, str], code: Path, tokens, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # noqa: ANN001
    out = tmp_path / "out"
    first = reproduce(monkeypatch, with_env, out, *RANDOM)
    assert first.exit_code == 0, first.output
    assert "done main:Random bathroom seed 0 budget 0.2" in first.output
    store = CellStore(out / "cells")
    [record] = store.records()
    made = record.provenance
    assert made is not None
    with EnvClient(with_env["IFR_ENV_URL"], tokens["evaluator"]) as env:
        served = env.benchmark()
    assert (made.commit, made.dirty, made.allow_dirty) == (git(code, "rev-parse", "HEAD"), False, False)
    assert (made.benchmark_version, made.benchmark_seed) == (served.benchmark_version, served.benchmark_seed)
    schedule = {"loops": 5, "interactions_per_loop": 1000, "ie_epochs": 6}  # the cpu preset's
    assert made.preset == "cpu" and made.training_schedule == schedule
    assert made.method == method_config(BY_NAME["Random"]) and made.model_versions == [] and made.seed == 0
    assert made.command == f"ifr reproduce --out {out} " + " ".join(RANDOM)
    assert made.run_id == runs(out)[0]["run_id"]

    path = store.path(record.cell)
    before = (path.read_bytes(), path.stat().st_mtime_ns)
    second = reproduce(monkeypatch, with_env, out, *RANDOM)
    assert second.exit_code == 0, second.output
    assert "done main:Random" not in second.output  # reused, not played again
    assert (path.read_bytes(), path.stat().st_mtime_ns) == before
    head = (out / "main.md").read_text().split("\n\n")[1]
    assert f"code `{made.commit}` (1)" in head and f"benchmark `{served.benchmark_version}` (1)" in head
    assert "preset `cpu` (1)" in head and "unknown" not in head


def test_cells_of_another_preset_benchmark_or_method_config_are_refused(
    with_env: dict[str, str], code: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    assert reproduce(monkeypatch, with_env, out, *RANDOM).exit_code == 0
    store = CellStore(out / "cells")
    [record] = store.records()
    assert record.provenance is not None
    served = record.provenance.benchmark_version
    path = store.path(record.cell)

    saved = json.loads(path.read_text())
    saved["provenance"]["benchmark_version"] = "v0-older"
    path.write_text(json.dumps(saved))
    refused = reproduce(monkeypatch, with_env, out, *RANDOM, "--preset", "paper")
    assert refused.exit_code == 2, refused.output
    assert f"benchmark_version: 'v0-older' vs '{served}'" in refused.output
    assert "preset: 'cpu' vs 'paper'" in refused.output
    assert "main:Random bathroom seed 0 budget 0.2" in refused.output and "--out" in refused.output
    assert json.loads(path.read_text()) == saved and store.records() == [store.finished(record.cell)]

    # the method's configuration: a Random cell saved with another graph threshold
    saved["provenance"]["benchmark_version"] = served
    saved["provenance"]["method"]["tau"] = 0.5
    path.write_text(json.dumps(saved))
    refused = reproduce(monkeypatch, with_env, out, *RANDOM)
    assert refused.exit_code == 2 and "method tau: 0.5 vs 0.9" in refused.output, refused.output

    # a cell this run would not play is still combined into its tables: another preset there is refused too
    saved["provenance"]["method"]["tau"] = 0.9
    path.write_text(json.dumps(saved))
    kitchen = Cell("main", "Random", "kitchen", "kitchen", 0, "0.2")
    store.finish(
        kitchen,
        record.scenes,
        model_version=None,
        trained=None,
        provenance=record.provenance.model_copy(update={"preset": "paper"}),
    )
    refused = reproduce(monkeypatch, with_env, out, *RANDOM)
    assert refused.exit_code == 2 and "preset: 'paper' vs 'cpu'" in refused.output, refused.output
    assert kitchen.label() in refused.output and "bathroom seed 0" not in refused.output

    store.path(kitchen).unlink()
    assert reproduce(monkeypatch, with_env, out, *RANDOM).exit_code == 0  # matching again: reused
    assert [r["outcome"] for r in runs(out)] == ["ok", "refused", "refused", "refused", "ok"]
    head = (out / "main.md").read_text().split("\n\n")[1]
    played = head.split("Commands that played cells here: ")[1].split("\n")[0]
    assert played.count("`ifr reproduce") == 1 and "paper" not in played  # the first run's: it played the cell


def test_a_dirty_tree_is_refused_without_allow_dirty_and_recorded_with_it(
    with_env: dict[str, str], code: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (code / "services" / "module.py").write_text("X = 2\n")  # a tracked file of the code, changed
    out = tmp_path / "out"
    refused = reproduce(monkeypatch, with_env, out, *RANDOM)
    assert refused.exit_code == 2 and "--allow-dirty" in refused.output and "-dirty" in refused.output
    assert not (out / "cells").exists()

    allowed = reproduce(monkeypatch, with_env, out, *RANDOM, "--allow-dirty")
    assert allowed.exit_code == 0, allowed.output
    [record] = CellStore(out / "cells").records()
    assert record.provenance is not None
    assert (record.provenance.dirty, record.provenance.allow_dirty) == (True, True)
    assert record.provenance.commit == git(code, "rev-parse", "HEAD")
    refusal, run = runs(out)
    assert refusal["outcome"] == "refused" and (refusal["dirty"], refusal["allow_dirty"]) == (True, False)
    assert run["outcome"] == "ok" and (run["dirty"], run["allow_dirty"]) == (True, True)
    assert f"code `{record.provenance.commit}-dirty` (1)" in (out / "main.md").read_text()


def test_a_missing_model_version_is_an_error_not_a_retrain(
    start_service, with_env: dict[str, str], code: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # noqa: ANN001
    env = {**with_env, "IFR_MODEL_URL": start_service("model", extra_env=TINY_SERVED).url}
    out = tmp_path / "out"
    state = out / "state" / "trainings.json"
    state.parent.mkdir(parents=True)
    saved = {"final/bathroom/seed0/cpu": {"run_id": "run-elsewhere", "model_version": "job-from-another-machine"}}
    state.write_text(json.dumps(saved))
    args = [*RANDOM, "--methods", "Ours-Final"]

    refused = reproduce(monkeypatch, env, out, *args)
    assert refused.exit_code == 2, refused.output
    assert "final/bathroom/seed0/cpu: job-from-another-machine" in refused.output and "--retrain" in refused.output
    assert "training final" not in refused.output
    assert json.loads(state.read_text()) == saved and not (out / "cells").exists()

    # --retrain asks for it: the training is attempted (the orchestrator here is unreachable)
    retrained = reproduce(monkeypatch, env, out, *args, "--retrain")
    assert retrained.exit_code == 1, retrained.output
    assert "training it again (--retrain)" in retrained.output and "training final on bathroom" in retrained.output
    assert [r["outcome"] for r in runs(out)] == ["refused", "failures"]


def test_every_invocation_appends_one_run(
    cli_env: dict[str, str], code: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    legacy_cells(out)
    # a directory whose reproduce.json predates `runs`: its commands are kept as the first runs
    (out / "reproduce.json").write_text(json.dumps({"commands": ["ifr reproduce --old"], "code_version": "abc"}))
    for k in (2, 3):
        answer = reproduce(monkeypatch, cli_env, out, "--report-only")
        assert answer.exit_code == 0, answer.output
        assert len(runs(out)) == k and runs(out)[-1]["report_only"] is True
        assert json.loads((out / "main.json").read_text())["provenance"]["runs"] == runs(out)
    assert runs(out)[0] == {"command": "ifr reproduce --old", "code_version": "abc", "report_only": False}

    (code / "pyproject.toml").write_text("[project]\nname = 'changed'\n")
    assert reproduce(monkeypatch, cli_env, out, "--report-only").exit_code == 2  # dirty: refused, recorded
    assert len(runs(out)) == 4 and runs(out)[-1]["outcome"] == "refused"
    assert reproduce(monkeypatch, cli_env, out, "--report-only", "--allow-dirty").exit_code == 0
    assert len(runs(out)) == 5 and runs(out)[-1]["allow_dirty"] is True
    # a run that fails before it plays anything (env unreachable) is recorded too
    assert reproduce(monkeypatch, cli_env, out, *RANDOM, "--allow-dirty").exit_code == 2
    assert len(runs(out)) == 6 and runs(out)[-1]["outcome"] == "error"


def test_report_only_on_cells_without_provenance_reports_them_as_unknown(
    cli_env: dict[str, str], code: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    legacy_cells(out)
    answer = reproduce(monkeypatch, cli_env, out, "--report-only")
    assert answer.exit_code == 0, answer.output
    head = (out / "main.md").read_text().split("\n\n")[1]
    assert "Provenance of the 2 cells: code unknown (2); benchmark unknown (2); preset unknown (2)" in head
    assert "unknown: saved before cells recorded their provenance" in head
    # the same figures as the committed table's (same cells, same bootstrap)
    committed = json.loads((REPO / "results" / "main.json").read_text())["rows"]
    expected = [r for r in committed if r["method"] == "Random" and r["room_type"] == "bathroom"]
    assert json.loads((out / "main.json").read_text())["rows"] == expected


def test_a_partial_cell_resumes_only_under_the_settings_that_began_it(
    with_env: dict[str, str], code: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    assert reproduce(monkeypatch, with_env, out, *RANDOM).exit_code == 0
    store = CellStore(out / "cells")
    [record] = store.records()
    assert record.provenance is not None and len(record.scenes) == 2

    def interrupted(**changes: object) -> None:
        """The cell as an interrupted run with these settings left it: one scene played."""
        store.path(record.cell).unlink(missing_ok=True)
        store.discard_partial(record.cell)
        store.append(record.cell, record.scenes[0])
        began = record.provenance.model_copy(update={"run_id": "earlier-run", **changes})  # type: ignore[union-attr]
        store.provenance_path(record.cell).write_text(began.model_dump_json())

    interrupted(preset="paper")
    refused = reproduce(monkeypatch, with_env, out, *RANDOM)
    assert refused.exit_code == 2 and "preset: 'paper' vs 'cpu'" in refused.output, refused.output
    assert "(partial)" in refused.output and store.finished(record.cell) is None

    interrupted()  # same settings, another run: resumed, and the cell says who played its first scenes
    resumed = reproduce(monkeypatch, with_env, out, *RANDOM)
    assert resumed.exit_code == 0, resumed.output
    again = store.finished(record.cell)
    assert again is not None and again.provenance is not None and again.scenes[0] == record.scenes[0]
    assert again.provenance.resumed_from is not None and again.provenance.resumed_from["run_id"] == "earlier-run"
    assert not store.provenance_path(record.cell).exists() and not store.partial_path(record.cell).exists()

    interrupted(model_versions=["job-elsewhere"])  # its scenes played other networks: the cell starts again
    replayed = reproduce(monkeypatch, with_env, out, *RANDOM)
    assert replayed.exit_code == 0 and "playing the cell again from its first scene" in replayed.output
    last = store.finished(record.cell)
    assert last is not None and last.provenance is not None and last.provenance.resumed_from is None
