"""`ifr reproduce`: the evaluation schedule of the paper's tables on the running stack. Trains what the
methods need through the orchestrator's runs API, plays every cell through real env episodes, writes
the tables and plots with their provenance. Resumable: rerun the same command after an interruption and
finished trainings and cells are reused (``<out>/state``, ``<out>/cells``)."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import typer

from services.cli.context import environment, service_urls
from services.common.auth import issue_token
from services.common.clients.env import EnvClient
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.reproduce.cells import CellStore
from services.reproduce.config import PRESETS, ROOM_TYPES, ReproduceConfig
from services.reproduce.methods import METHODS
from services.reproduce.report import write_all
from services.reproduce.schedule import Schedule
from services.reproduce.training import Trainer

ALL_METHODS = ",".join(m.name for m in METHODS)


def code_version() -> str:
    """The git commit of the code, with "-dirty" when the code that runs (services/, pyproject.toml)
    differs from it; results and docs do not count, since a reproduce writes results/ itself."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "services", "pyproject.toml"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return head + ("-dirty" if dirty else "")


def _versions(pairs: list[str]) -> dict[str, str]:
    out = {}
    for pair in pairs:
        role, sep, version = pair.partition("=")
        if not sep or role not in ("final", "random_explore", "no_binary_prior"):
            raise typer.BadParameter(
                f"{pair!r}: expected ROLE=VERSION, ROLE one of final, random_explore, no_binary_prior"
            )
        out[role] = version
    return out


def reproduce(
    room_type: list[str] = typer.Option(
        None, "--room-type", help=f"repeatable; default all of {', '.join(ROOM_TYPES)}"
    ),
    preset: str = typer.Option("cpu", help=f"training preset of the runs: {' | '.join(PRESETS)}"),
    seeds: int = typer.Option(1, help="training seeds 0..K-1 of the --seeded-methods (others: seed 0)"),
    out: Path = typer.Option(Path("results"), help="where tables, plots, cells and state go"),
    methods: str = typer.Option(ALL_METHODS, help="comma-separated methods"),
    seeded_methods: str = typer.Option("Ours-Final,Abla-RandomExplore", help="methods played with every seed"),
    budgets: str = typer.Option("0.1,0.2,stop", help="fractions of the objects, and/or 'stop' (uncertainty stop)"),
    max_scenes: int = typer.Option(0, help="test scenes per set (0: all)"),
    max_train_scenes: int = typer.Option(0, help="training scenes for the Interaction-Exploration replay (0: all)"),
    loops: int = typer.Option(0, help="explore-train loops per run (0: the preset's)"),
    interactions_per_loop: int = typer.Option(0, help="interactions per loop (0: the preset's)"),
    ie_epochs: int = typer.Option(0, help="Interaction-Exploration training epochs (0: the preset's)"),
    version: list[str] = typer.Option(None, "--version", help="ROLE=VERSION: use this model version, do not train"),
    train: bool = typer.Option(
        True, "--train/--no-train", help="--no-train: roles without --version use the served one"
    ),
    transfer: bool = typer.Option(True, "--transfer/--no-transfer"),
    edge_ablation: bool = typer.Option(True, "--edge-ablation/--no-edge-ablation"),
    calibration: bool = typer.Option(True, "--calibration/--no-calibration"),
    bootstrap: int = typer.Option(2000, help="bootstrap resamples of the 95% intervals"),
    report_only: bool = typer.Option(False, "--report-only", help="only rewrite tables and plots from saved cells"),
) -> None:
    try:
        config = ReproduceConfig(
            out=out,
            room_types=tuple(room_type or ROOM_TYPES),
            preset=preset,
            seeds=seeds,
            seeded_methods=tuple(m for m in seeded_methods.split(",") if m),
            methods=tuple(m for m in methods.split(",") if m),
            budgets=tuple(b.strip() for b in budgets.split(",") if b.strip()),
            max_scenes=max_scenes or None,
            max_train_scenes=max_train_scenes or None,
            loops=loops or None,
            interactions_per_loop=interactions_per_loop or None,
            ie_epochs=ie_epochs or None,
            train=train,
            versions=_versions(version or []),
            transfer=transfer,
            edge_ablation=edge_ablation,
            calibration=calibration,
            bootstrap_resamples=bootstrap,
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None
    meta = _provenance(config, report_only)
    failures: list[str] = []
    if not report_only:
        failures = _run_schedule(config, meta)
    records = CellStore(config.out / "cells").records()
    meta.update(finished_at=time.time(), elapsed_s=round(time.time() - meta["started_at"], 1), failures=failures)
    written = write_all(config.out, records, meta, config.bootstrap_resamples)
    typer.echo(f"wrote {len(written)} files under {config.out} ({meta['elapsed_s']} s): see {config.out / 'main.md'}")
    if failures:
        typer.echo(f"{len(failures)} failures (rerun the same command to retry them):", err=True)
        for line in failures:
            typer.echo(f"  {line}", err=True)
        raise typer.Exit(1)


def _provenance(config: ReproduceConfig, report_only: bool) -> dict[str, Any]:
    """What the outputs were made by. The tables span every command that wrote into the same
    directory, so each one is kept in `runs` with its code version; a `--report-only` rewrite is
    recorded as such and makes no cell."""
    command = "ifr " + shlex.join(sys.argv[1:])
    previous = config.out / "reproduce.json"
    runs: list[dict[str, Any]] = []
    old: dict[str, Any] = {}
    if previous.exists():
        try:
            old = json.loads(previous.read_text())
        except ValueError:
            old = {}
        runs = list(old.get("runs", []))
        if not runs:  # written before `runs` existed: its last command is the one its code version is of
            commands = list(old.get("commands", []))
            runs = [{"command": c, "code_version": None, "report_only": False} for c in commands]
            if runs:
                runs[-1]["code_version"] = old.get("code_version")
    version, started = code_version(), time.time()
    runs.append({"command": command, "code_version": version, "report_only": report_only, "started_at": started})
    meta: dict[str, Any] = {
        "command": command,
        "commands": [r["command"] for r in runs],
        "runs": runs,
        "cwd": os.getcwd(),
        "config": config.to_dict(),
        # the env service names it when the schedule starts; a report-only rewrite keeps the one saved
        "benchmark_version": old.get("benchmark_version") if report_only else None,
        "benchmark_seed": old.get("benchmark_seed") if report_only else None,
        "code_version": version,
        "started_at": started,
    }
    trainings = config.out / "state" / "trainings.json"
    if report_only and trainings.exists():  # a schedule run sets it from the trainer's state
        meta["trainings"] = json.loads(trainings.read_text())
    return meta


def _run_schedule(config: ReproduceConfig, meta: dict[str, Any]) -> list[str]:
    """Train what is missing and play every missing cell; returns the failures."""
    env_vars = environment()
    secret = env_vars.get("IFR_AUTH_SECRET")
    if not secret:
        typer.echo("no IFR_AUTH_SECRET (environment or var/stack.env): run `make up` first", err=True)
        raise typer.Exit(2)
    token = issue_token(secret, "reproduce", ["admin"], ttl_seconds=7 * 24 * 3600)
    urls = service_urls()
    with EnvClient(urls["env"], token, timeout=120) as env, ModelClient(urls["model"], token, timeout=300) as model:
        try:  # what the cells are played on, from env itself (its ready answer): one call at the start
            benchmark = env.benchmark()
        except (ApiError, httpx.HTTPError) as exc:
            typer.echo(f"env at {urls['env']} is not ready ({exc}): run `make up` first", err=True)
            raise typer.Exit(2) from None
        meta.update(benchmark_version=benchmark.benchmark_version, benchmark_seed=benchmark.benchmark_seed)
        meta["runs"][-1].update(benchmark_version=benchmark.benchmark_version)
        earlier = {r.get("benchmark_version") for r in meta["runs"][:-1] if not r.get("report_only")} - {None}
        if earlier - {benchmark.benchmark_version}:
            typer.echo(
                f"warning: cells under {config.out} were played on benchmark {', '.join(sorted(earlier))}, "
                f"env now serves {benchmark.benchmark_version}: the tables will mix them",
                err=True,
            )
        trainer = Trainer(
            config,
            env,
            model,
            orchestrator_url=urls["orchestrator"],
            token=token,
            progress=typer.echo,
        )
        schedule = Schedule(config, env, model, trainer, progress=typer.echo)
        schedule.run()
    meta["trainings"] = trainer.state.data
    return schedule.failures
