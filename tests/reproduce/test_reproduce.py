"""`ifr reproduce` end to end on the real stack (env and model service processes, Redis): a tiny
schedule writes every output file, and a rerun resumes instead of replaying.

Training through the orchestrator's runs API: ``test_reproduce_trains_through_the_orchestrator``
(slow: real explore-train runs); the others use the version the model service already serves
(``--no-train``: a random-init tiny network)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from services.reproduce.cells import CellStore
from services.reproduce.report import OUTPUT_FILES
from services.stack.processes import wait_ready

ENV_POINTS = 2048
TINY_SERVED = {"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": f'{{"n_points": {ENV_POINTS}}}'}
TINY_SCHEDULE = [
    "--room-type",
    "bathroom",
    "--max-scenes",
    "3",
    "--max-train-scenes",
    "2",
    "--budgets",
    "0.2,stop",
    "--loops",
    "1",
    "--interactions-per-loop",
    "16",
    "--ie-epochs",
    "1",
    "--bootstrap",
    "200",
]


@pytest.fixture
def stack(start_service, service_env) -> dict[str, str]:  # noqa: ANN001
    env = start_service("env", wait=False)  # side by side, then waited for
    model = start_service("model", extra_env=TINY_SERVED, wait=False)
    for handle in (env, model):
        wait_ready(handle.url, timeout=120, pid=handle.pid, log_path=handle.log_path)
    return {**service_env, "IFR_ENV_URL": env.url, "IFR_MODEL_URL": model.url, "IFR_ORCH_URL": "http://127.0.0.1:9"}


def reproduce(env: dict[str, str], out: Path, *args: str) -> subprocess.CompletedProcess:
    # --allow-dirty: the working copy these tests run from is shared, so whether its code is committed is
    # not theirs to say (test_provenance.py tests the refusal on a checkout of its own)
    command = [
        sys.executable,
        "-m",
        "services.cli.main",
        "reproduce",
        "--out",
        str(out),
        "--allow-dirty",
        *TINY_SCHEDULE,
        *args,
    ]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=900, cwd=os.getcwd())


def test_reproduce_writes_every_output_and_resumes(stack, tmp_path: Path) -> None:  # noqa: ANN001
    out = tmp_path / "results"
    first = reproduce(stack, out, "--no-train")
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    for name in (*OUTPUT_FILES, "reliability_bathroom.png", "qualitative_bathroom.png"):
        assert (out / name).stat().st_size > 0, name

    main = json.loads((out / "main.json").read_text())
    rows = {(r["method"], r["budget"]): r for r in main["rows"]}
    assert {m for m, _ in rows} >= {
        "Random",
        "Ours-Final",
        "Ours-PriorOnly",
        "Interaction-Exploration",
        "Abla-NoBinaryPrior",
        "Ours-InfoGain",
    }
    for row in main["rows"]:
        assert {"method", "room_type", "budget", "precision", "recall", "f1", "mcc", "ci_f1"} <= set(row)
        assert row["room_type"] == "bathroom" and row["scenes"] == 3
        assert row["ci_f1"][0] <= row["f1"] <= row["ci_f1"][1]
    assert ("Ours-Final", "stop") in rows and ("Random", "stop") not in rows
    assert rows[("Ours-PriorOnly", "20%")]["mean_interactions"] == 0
    # the random-init network is never confident: the stop mode touches every object
    assert rows[("Ours-Final", "stop")]["mean_interactions"] > rows[("Ours-Final", "20%")]["mean_interactions"]
    assert main["provenance"]["untrained"] is True and "--no-train" in main["provenance"]["command"]
    assert "random-init" in (out / "main.md").read_text()
    claims = json.loads((out / "summary.json").read_text())["checks"]
    assert {c["budget"] for c in claims} == {"20%"}  # the budgets played (not the stop mode)
    assert all(c["room_type"] == "bathroom" and c["verdict"] != "missing" for c in claims), claims
    assert "posterior above the prior" in (out / "summary.md").read_text()
    meta = json.loads((out / "reproduce.json").read_text())
    assert meta["code_version"] and meta["benchmark_version"] and meta["config"]["seeds"] == 1
    transfer = json.loads((out / "transfer.json").read_text())["rows"]
    tested = {r["test_set"] for r in transfer if r["train_room"] == "bathroom"}
    assert tested == {"bathroom", "kitchen", "bedroom", "living_room", "ood"}  # every other room type and OOD
    edges = json.loads((out / "edge_ablation.json").read_text())["rows"]
    assert len(edges) == 6
    calibration = json.loads((out / "calibration.json").read_text())
    # the temperature is fitted on the training split's held-out validation scenes, never a test scene,
    # and the calibrated rows play every test scene, as the others do
    assert calibration["temperature_effect"] and all(r["scenes"] == 3 for r in calibration["temperature_effect"])
    fitted = json.loads((out / "state" / "trainings.json").read_text())["temperature-trainval/bathroom/seed0/cpu"]
    assert len(fitted["validation"]) == 10 and all("-train-" in s for s in fitted["validation"]), fitted
    played = {r.scene_id for c in CellStore(out / "cells").records("main") for r in c.scenes}
    assert played and not set(fitted["validation"]) & played

    # resumable: drop one finished cell and leave a partial file of one of its scenes; the rerun plays
    # exactly the two missing scenes of that cell and nothing else
    store = CellStore(out / "cells")
    record = next(r for r in store.records("main") if r.method == "Ours-Final" and r.budget == "0.2")
    path = store.path(record.cell)
    path.unlink()
    store.append(record.cell, record.scenes[0])
    before = {p: p.stat().st_mtime_ns for p in (out / "cells").rglob("*.json")}
    second = reproduce(stack, out, "--no-train")
    assert second.returncode == 0, second.stderr[-3000:]
    after = {p: p.stat().st_mtime_ns for p in (out / "cells").rglob("*.json")}
    assert before == {p: t for p, t in after.items() if p != path}, "finished cells were played again"
    again = store.finished(record.cell)
    assert again is not None and [s.scene_id for s in again.scenes] == [s.scene_id for s in record.scenes]
    assert again.scenes[0] == record.scenes[0]  # taken from the partial file, not replayed

    # a report-only rewrite keeps the commands that made the cells and says it only rewrote the tables
    rows_before = json.loads((out / "main.json").read_text())["rows"]
    third = reproduce(stack, out, "--no-train", "--report-only")
    assert third.returncode == 0, third.stderr[-3000:]
    assert json.loads((out / "main.json").read_text())["rows"] == rows_before
    runs = json.loads((out / "reproduce.json").read_text())["runs"]
    assert [r["report_only"] for r in runs] == [False, False, True] and all(r["code_version"] for r in runs)
    head = (out / "main.md").read_text().split("\n\n")[1]
    assert head.count("--no-train") == 3 and "Tables rewritten from the saved cells" in head
    assert "--report-only" in head.split("Tables rewritten")[1]


def test_bad_options_are_refused_before_anything_runs(service_env, tmp_path: Path) -> None:  # noqa: ANN001
    answer = reproduce(service_env, tmp_path / "r", "--no-train", "--methods", "Ours-Final,NoSuchMethod")
    assert answer.returncode == 2 and "NoSuchMethod" in answer.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_reproduce_trains_through_the_orchestrator(request, start_service, tmp_path: Path) -> None:  # noqa: ANN001
    stack = request.getfixturevalue("stack")  # env and model first: the orchestrator finds them
    orchestrator = start_service("orchestrator")
    env = {**stack, "IFR_ORCH_URL": orchestrator.url}
    out = tmp_path / "results"
    answer = reproduce(
        env, out, "--methods", "Ours-Final,Abla-RandomAdapt", "--no-transfer", "--no-edge-ablation", "--no-calibration"
    )
    assert answer.returncode == 0, answer.stdout[-3000:] + answer.stderr[-3000:]
    state = json.loads((out / "state" / "trainings.json").read_text())
    final = state["final/bathroom/seed0/cpu"]
    assert final["run_id"] and final["model_version"]
    rows = json.loads((out / "main.json").read_text())["rows"]
    # test-time-only methods reuse Ours-Final's trained version
    assert {tuple(r["model_versions"]) for r in rows} == {(final["model_version"],)}
    assert all(np.isfinite(r["f1"]) for r in rows)

    # a saved run id this orchestrator never saw (results/state came from another machine) is run
    # again when a cell needs its version
    state["final/bathroom/seed0/cpu"] = {"run_id": "run-from-another-machine", "spec": final["spec"]}
    (out / "state" / "trainings.json").write_text(json.dumps(state))
    store = CellStore(out / "cells")
    store.path(next(r for r in store.records("main") if r.method == "Ours-Final").cell).unlink()
    again = reproduce(env, out, "--methods", "Ours-Final", "--no-transfer", "--no-edge-ablation", "--no-calibration")
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "unknown to this orchestrator" in again.stdout + again.stderr
    retrained = json.loads((out / "state" / "trainings.json").read_text())["final/bathroom/seed0/cpu"]
    assert retrained["run_id"] not in {"run-from-another-machine", final["run_id"]} and retrained["model_version"]

    # a saved version this model store does not hold is an error, and trained again only with --retrain
    state["final/bathroom/seed0/cpu"] = {**retrained, "model_version": "job-from-another-machine"}
    (out / "state" / "trainings.json").write_text(json.dumps(state))
    store.path(next(r for r in store.records("main") if r.method == "Ours-Final").cell).unlink()
    only_final = ["--methods", "Ours-Final", "--no-transfer", "--no-edge-ablation", "--no-calibration"]
    refused = reproduce(env, out, *only_final)
    assert refused.returncode == 2 and "--retrain" in refused.stderr, refused.stdout[-3000:] + refused.stderr[-3000:]
    third = reproduce(env, out, *only_final, "--retrain")
    assert third.returncode == 0, third.stdout[-3000:] + third.stderr[-3000:]
    assert "not in this model store" in third.stdout + third.stderr
    fresh = json.loads((out / "state" / "trainings.json").read_text())["final/bathroom/seed0/cpu"]
    assert fresh["model_version"] not in {"job-from-another-machine", retrained["model_version"]}
