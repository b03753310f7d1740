"""Test F1 of every loop's version of the evaluation's trained runs, next to the validation F1 the run
saw after that loop: does the ranking of methods hold from loop to loop, or is it one draw?

    .venv/bin/python bench/probe_loops.py --room-type kitchen [--results results] [--out var/probe-loops]
        [--budgets 0.1,0.2] [--seed 0]

Reads the run ids that ``ifr reproduce`` saved (``<results>/state/trainings.json``) for Ours-Final,
Abla-RandomExplore and Abla-NoBinaryPrior, asks the orchestrator for each run's loops (model version,
validation F1), and plays each loop's versions on the room's test scenes with
``ifr reproduce --version ROLE=V`` into ``<out>/<room>/loop<k>`` (resumable: finished cells are kept).
Writes ``<out>/<room>/loops.md``, ``loops.json`` and ``loops.png`` and prints the table. Needs the
stack up (``make up``) with the model store that holds the runs' versions. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.cli.context import environment, service_urls  # noqa: E402
from services.common.auth import issue_token  # noqa: E402
from services.common.clients.orchestrator import OrchestratorClient  # noqa: E402
from services.reproduce.tables import markdown_table  # noqa: E402
from services.reproduce.training import training_key  # noqa: E402

ROLE_METHODS = {"final": "Ours-Final", "random_explore": "Abla-RandomExplore", "no_binary_prior": "Abla-NoBinaryPrior"}


def loops_of_runs(results: Path, room: str, seed: int, preset: str) -> dict[str, list[dict]]:
    """role -> [{loop, version, validation_f1}] of the runs the evaluation trained."""
    state = json.loads((results / "state" / "trainings.json").read_text())
    secret = environment().get("IFR_AUTH_SECRET")
    if not secret:
        sys.exit("no IFR_AUTH_SECRET (environment or var/stack.env): run `make up` first")
    token = issue_token(secret, "probe-loops", ["evaluator"], ttl_seconds=3600)
    out: dict[str, list[dict]] = {}
    with OrchestratorClient(service_urls()["orchestrator"], token) as client:
        for role in ROLE_METHODS:
            run_id = state.get(training_key(role, room, seed, preset), {}).get("run_id")
            if run_id is None:
                print(f"{role}: no run saved for {room} seed {seed}; skipped")
                continue
            run = client.run(run_id)
            out[role] = [
                {"loop": s.loop, "version": s.model_version, "validation_f1": s.validation_f1}
                for s in run.loops
                if s.model_version
            ]
    return out


def play(room: str, loop: int, versions: dict[str, str], budgets: str, out: Path) -> Path:
    target = out / room / f"loop{loop}"
    command = [
        sys.executable, "-m", "services.cli.main", "reproduce", "--room-type", room, "--out", str(target),
        "--methods", ",".join(ROLE_METHODS[r] for r in versions), "--budgets", budgets,
        "--no-transfer", "--no-edge-ablation", "--no-calibration",
    ]  # fmt: skip
    for role, version in versions.items():
        command += ["--version", f"{role}={version}"]
    print(f"loop {loop}: {' '.join(command[2:])}", flush=True)
    subprocess.run(command, check=True, env={**os.environ, "OMP_WAIT_POLICY": "PASSIVE"})
    return target


def plot(rows: list[dict], budgets: list[str], path: Path, room: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(budgets), figsize=(5 * len(budgets), 3.8), sharey=True)
    axes = [axes] if len(budgets) == 1 else list(axes)
    for ax, budget in zip(axes, budgets, strict=True):
        for k, method in enumerate(ROLE_METHODS.values()):
            mine = [r for r in rows if r["method"] == method]
            if not mine:
                continue
            xs = [r["loop"] for r in mine]
            test = [r[f"test_f1_{budget}"] for r in mine]
            ax.plot(xs, test, marker="o", label=f"{method} test", color=f"C{k}")
            validation = [r["validation_f1"] for r in mine]
            ax.plot(xs, validation, ls="--", color=f"C{k}", alpha=0.6, label=f"{method} validation (20%)")
        ax.set_title(f"{room}: test F1 at {budget} after each loop")
        ax.set_xlabel("loop")
        ax.set_xticks(sorted({r["loop"] for r in rows}))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("F1")
    axes[-1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--room-type", required=True)
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--out", type=Path, default=Path("var/probe-loops"))
    ap.add_argument("--budgets", default="0.1,0.2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default="cpu")
    args = ap.parse_args()
    room = args.room_type
    loops = loops_of_runs(args.results, room, args.seed, args.preset)
    n = max((len(v) for v in loops.values()), default=0)
    labels = {"0.1": "10%", "0.2": "20%"}
    budgets = [labels.get(b, b) for b in args.budgets.split(",")]
    rows = []
    for k in range(n):
        versions = {role: ls[k]["version"] for role, ls in loops.items() if k < len(ls)}
        main = json.loads((play(room, k, versions, args.budgets, args.out) / "main.json").read_text())["rows"]
        f1 = {(r["method"], r["budget"]): r for r in main}
        for role, version in versions.items():
            method = ROLE_METHODS[role]
            row = {"method": method, "loop": k, "version": version, "validation_f1": loops[role][k]["validation_f1"]}
            for b in budgets:
                cell = f1.get((method, b))
                row[f"test_f1_{b}"] = cell["f1"] if cell else float("nan")
                row[f"ci_f1_{b}"] = cell["ci_f1"] if cell else None
            rows.append(row)
    rows.sort(key=lambda r: (list(ROLE_METHODS.values()).index(r["method"]), r["loop"]))
    where = args.out / room
    where.mkdir(parents=True, exist_ok=True)
    command = "bench/probe_loops.py " + " ".join(sys.argv[1:])
    (where / "loops.json").write_text(json.dumps({"command": command, "rows": rows}, indent=2))
    table = markdown_table(
        ["method", "loop", "version", "validation F1 (20%)", *[f"test F1 {b}" for b in budgets]],
        [
            [r["method"], r["loop"], r["version"], r["validation_f1"], *[r[f"test_f1_{b}"] for b in budgets]]
            for r in rows
        ],
    )
    text = f"# {room}: every loop's version on the test scenes\n\n`{command}`\n\n" + table
    (where / "loops.md").write_text(text)
    plot(rows, budgets, where / "loops.png", room)
    print(text)


if __name__ == "__main__":
    main()
