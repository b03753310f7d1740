"""`ifr reproduce`: the evaluation schedule of the paper's tables on the running stack. Trains what the
methods need through the orchestrator's runs API, plays every cell through real env episodes, writes
the tables and plots with their provenance. Resumable: rerun the same command after an interruption and
finished trainings and cells are reused (``<out>/state``, ``<out>/cells``), as long as they were made
with this run's benchmark, preset and method configuration (``services/reproduce/provenance.py``).

Refused (exit 2, recorded in ``runs``): a dirty tree without ``--allow-dirty``, finished cells made
with other settings, a saved model version the model store does not hold without ``--retrain``."""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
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
from services.reproduce.provenance import ProvenanceMismatch, RunContext, RunLog, code_version, new_run_id

ALL_METHODS = ",".join(m.name for m in METHODS)


def _refusals() -> tuple[type[Exception], ...]:
    """What refuses a schedule. The schedule, its trainer (torch) and the report (matplotlib) are imported
    when a reproduction runs, not by every `ifr` command (each one imports this module)."""
    from services.reproduce.training import MissingModelVersion

    return (ProvenanceMismatch, MissingModelVersion)


class Refused(Exception):
    """Refused before anything was trained or played (exit 2)."""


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
    retrain: bool = typer.Option(
        False,
        "--retrain",
        help="train again a saved model version the model store does not hold (else an error): the cells "
        "still to play then use the new version, the finished ones keep theirs",
    ),
    allow_dirty: bool = typer.Option(
        False,
        "--allow-dirty",
        help="run although the code (services/, pyproject.toml) differs from its commit; recorded in "
        "every cell and run",
    ),
    transfer: bool = typer.Option(True, "--transfer/--no-transfer"),
    edge_ablation: bool = typer.Option(True, "--edge-ablation/--no-edge-ablation"),
    budget_rule: bool = typer.Option(
        False, "--budget-rule", help="also play Random under the paper's release's budget rule (budget_rule.md)"
    ),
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
            retrain=retrain,
            versions=_versions(version or []),
            transfer=transfer,
            edge_ablation=edge_ablation,
            budget_rule=budget_rule,
            calibration=calibration,
            bootstrap_resamples=bootstrap,
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None
    from services.reproduce.report import write_all

    refusals = _refusals()
    started = time.time()
    context = RunContext(
        run_id=new_run_id(started),
        command="ifr " + shlex.join(sys.argv[1:]),
        code=code_version(),
        allow_dirty=allow_dirty,
        preset=config.preset,
        training_schedule=config.training_schedule(),
    )
    log = RunLog(config.out)
    meta = _provenance(config, context, report_only, started, log)
    failures: list[str] = []
    try:
        if context.code.dirty is not False and not allow_dirty:
            raise Refused(
                f"the code is {context.code.label}: its tracked files under services/ or pyproject.toml differ "
                "from the commit (or it is no git checkout), so no commit names what would make these cells "
                "and tables. Commit first, or pass --allow-dirty (recorded in every cell and run)."
            )
        if not report_only:
            failures = _run_schedule(config, context, meta, log)
    except Refused as exc:
        log.update(context.run_id, outcome="refused", reason=str(exc), finished_at=time.time())
        typer.echo(f"refused: {exc}", err=True)
        raise typer.Exit(2) from None
    except refusals as exc:  # raised while the schedule ran: what it played so far is saved
        log.update(context.run_id, outcome="stopped", reason=str(exc), finished_at=time.time())
        typer.echo(f"stopped: {exc}", err=True)
        raise typer.Exit(2) from None
    except BaseException as exc:  # interrupted, or the stack went away: the entry says so
        outcome = "interrupted" if isinstance(exc, KeyboardInterrupt) else "error"
        reason = f"exit code {exc.exit_code}" if isinstance(exc, typer.Exit) else f"{type(exc).__name__}: {exc}"
        log.update(context.run_id, outcome=outcome, reason=reason, finished_at=time.time())
        raise
    records = CellStore(config.out / "cells").records()
    finished = time.time()
    meta.update(finished_at=finished, elapsed_s=round(finished - started, 1), failures=failures)
    meta["runs"] = log.update(
        context.run_id, outcome="failures" if failures else "ok", failures=len(failures), finished_at=finished
    )
    written = write_all(config.out, records, meta, config.bootstrap_resamples)
    typer.echo(f"wrote {len(written)} files under {config.out} ({meta['elapsed_s']} s): see {config.out / 'main.md'}")
    if failures:
        typer.echo(f"{len(failures)} failures (rerun the same command to retry them):", err=True)
        for line in failures:
            typer.echo(f"  {line}", err=True)
        raise typer.Exit(1)


def _provenance(
    config: ReproduceConfig, context: RunContext, report_only: bool, started: float, log: RunLog
) -> dict[str, Any]:
    """What the outputs were made by; appends this invocation to ``runs`` (the tables span every
    command that wrote into the same directory, so each one is kept with its code version; a
    `--report-only` rewrite is recorded as such and makes no cell)."""
    previous = config.out / "reproduce.json"
    old: dict[str, Any] = {}
    if previous.exists():
        try:
            old = json.loads(previous.read_text())
        except ValueError:
            old = {}
    entry = {
        "run_id": context.run_id,
        "command": context.command,
        "code_version": context.code.label,
        "commit": context.code.commit,
        "dirty": context.code.dirty,
        "allow_dirty": context.allow_dirty,
        "retrain": config.retrain,
        "report_only": report_only,
        "preset": config.preset,
        "started_at": started,
    }
    runs = log.start(entry)
    meta: dict[str, Any] = {
        "command": context.command,
        "commands": [r.get("command") for r in runs],
        "runs": runs,
        "run_id": context.run_id,
        "cwd": os.getcwd(),
        "config": config.to_dict(),
        # the env service names it when the schedule starts; a report-only rewrite keeps the one saved
        # (each cell names its own: the tables' heads count them)
        "benchmark_version": old.get("benchmark_version") if report_only else None,
        "benchmark_seed": old.get("benchmark_seed") if report_only else None,
        "code_version": context.code.label,
        "allow_dirty": context.allow_dirty,
        "started_at": started,
    }
    trainings = config.out / "state" / "trainings.json"
    if report_only and trainings.exists():  # a schedule run sets it from the trainer's state
        meta["trainings"] = json.loads(trainings.read_text())
    return meta


def _run_schedule(config: ReproduceConfig, context: RunContext, meta: dict[str, Any], log: RunLog) -> list[str]:
    """Train what is missing and play every missing cell; returns the failures. Refused before
    anything runs when finished cells disagree with this run or a saved version is missing."""
    env_vars = environment()
    secret = env_vars.get("IFR_AUTH_SECRET")
    if not secret:
        typer.echo("no IFR_AUTH_SECRET (environment or var/stack.env): run `make up` first", err=True)
        raise typer.Exit(2)
    token = issue_token(secret, "reproduce", ["admin"], ttl_seconds=7 * 24 * 3600)
    from services.reproduce.schedule import Schedule
    from services.reproduce.training import Trainer

    urls = service_urls()
    with EnvClient(urls["env"], token, timeout=120) as env, ModelClient(urls["model"], token, timeout=300) as model:
        try:  # what the cells are played on, from env itself (its ready answer): one call at the start
            benchmark = env.benchmark()
        except (ApiError, httpx.HTTPError) as exc:
            typer.echo(f"env at {urls['env']} is not ready ({exc}): run `make up` first", err=True)
            raise typer.Exit(2) from None
        meta.update(benchmark_version=benchmark.benchmark_version, benchmark_seed=benchmark.benchmark_seed)
        log.update(context.run_id, benchmark_version=benchmark.benchmark_version)
        context = dataclasses.replace(
            context, benchmark_version=benchmark.benchmark_version, benchmark_seed=benchmark.benchmark_seed
        )
        trainer = Trainer(
            config,
            env,
            model,
            orchestrator_url=urls["orchestrator"],
            token=token,
            progress=typer.echo,
        )
        schedule = Schedule(config, env, model, trainer, context, progress=typer.echo)
        try:
            schedule.preflight()
        except _refusals() as exc:
            raise Refused(str(exc)) from None
        schedule.run()
    meta["trainings"] = trainer.state.data
    return schedule.failures
