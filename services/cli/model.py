"""`ifr model ...`: what the model service serves, and changing it (an admin token minted from the
stack's secret): list the versions and routes, promote a version (by default or for one room type),
roll back to the version before, read the promotion log; fit a version's calibration on training-split
scenes; check what a robot gets on test scenes."""

from __future__ import annotations

import json
import subprocess
import time
from dataclasses import asdict
from pathlib import Path

import typer

from services.cli import calibrate as calibration
from services.cli.context import environment, service_urls
from services.common.adaptation import RULES
from services.common.auth import issue_token
from services.common.clients.env import EnvClient
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.common.schemas.models import CalibrationMap, CalibrationSet, CardUpdate, ValidationFigures

ROOM_TYPES = ("bathroom", "bedroom", "kitchen", "living_room")

app = typer.Typer(help="Model versions, what is served for which room type, promotions and rollbacks.")


def code_version() -> str | None:
    """The git commit of this checkout (None outside one): what a written figure was measured with."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _client() -> ModelClient:
    secret = environment().get("IFR_AUTH_SECRET")
    if not secret:
        typer.echo("no IFR_AUTH_SECRET (nor var/stack.env): run `make up` first", err=True)
        raise typer.Exit(2)
    return ModelClient(service_urls()["model"], issue_token(secret, "cli", ["admin"], ttl_seconds=3600))


def _fail(exc: ApiError) -> None:
    typer.echo(f"{exc.status} {exc.code}: {exc.message}", err=True)
    raise typer.Exit(1)


@app.command("list")
def list_models() -> None:
    """The store's versions and what each room type is served by."""
    with _client() as client:
        page = client.models(limit=500)
    typer.echo(f"default: {page.promoted}")
    for room, version in page.routes.items():
        typer.echo(f"{room}: {version}")
    for m in page.items:
        typer.echo(f"  {m.version}  trained={m.trained}  {time.strftime('%F %T', time.gmtime(m.created_at))}")


@app.command("promote")
def promote(
    version: str,
    room_type: str | None = typer.Option(None, help="serve it for this room type only (a specialist)"),
    why: str = typer.Option("", help="kept in the promotion log"),
) -> None:
    """Serve VERSION from now on (by default, or for one room type)."""
    with _client() as client:
        try:
            client.promote(version, room_type=room_type, why=why)
        except ApiError as exc:
            _fail(exc)
    typer.echo(f"{version} now serves {room_type or 'the default'}")


@app.command("rollback")
def rollback(
    room_type: str | None = typer.Option(None, help="the room type's specialist (default: the default)"),
    why: str = typer.Option("", help="kept in the promotion log"),
) -> None:
    """Serve again the version the current one replaced."""
    with _client() as client:
        try:
            back = client.rollback(room_type=room_type, why=why)
        except ApiError as exc:
            _fail(exc)
    typer.echo(f"{room_type or 'the default'} is served by {back.version} again")


@app.command("log")
def log(limit: int = typer.Option(20)) -> None:
    """Promotions, newest first: when, what, for which room type, by whom, why."""
    with _client() as client:
        entries = client.promotions(limit).items
    for p in entries:
        when = time.strftime("%F %T", time.gmtime(p.at))
        kind = "rollback" if p.rollback else "promote"
        typer.echo(
            f"{when}  {kind:<8} {p.room_type or 'default':<12} {p.version} (was {p.previous}) by {p.by}: {p.why}"
        )


def _env() -> EnvClient:
    secret = environment()["IFR_AUTH_SECRET"]
    return EnvClient(service_urls()["env"], issue_token(secret, "cli", ["admin"], ttl_seconds=3600))


@app.command("calibrate")
def calibrate(
    version: str,
    room_type: list[str] = typer.Option(
        list(ROOM_TYPES), "--room-type", help="the room types whose validation scenes it fits on (repeat)"
    ),
    scenes: int = typer.Option(10, min=2, help="held-out training-split scenes per room type (a run's default)"),
    budget_fraction: float = typer.Option(0.2, help="the budget the scenes are played at"),
) -> None:
    """Fit VERSION's calibration of R^s and of posteriors on training-split validation scenes, and set it."""
    with _client() as model, _env() as env:
        ids = [s for room in room_type for s in calibration.validation_scenes(env, room, scenes)]
        typer.echo(f"fitting {version} on {len(ids)} training-split scenes ({', '.join(room_type)})")
        fitted = calibration.fit(env, model, version, ids, budget_fraction)
        body = CalibrationSet(
            prior=CalibrationMap(**fitted.prior.calibration.to_dict()),  # type: ignore[arg-type]
            posterior=CalibrationMap(**fitted.posterior.calibration.to_dict()),  # type: ignore[arg-type]
            fitted_on=ids,
            report={"prior": fitted.prior.held_out, "posterior": fitted.posterior.held_out, "budget": budget_fraction},
        )
        model.update_card(version, CardUpdate(calibration=body))
        f1 = {rule: calibration.validation_f1(env, model, version, ids, budget_fraction, rule) for rule in RULES}
        best = max(RULES, key=lambda r: (f1[r], r == "uncertainty"))  # a tie keeps the paper's rule
        figures = ValidationFigures(scenes=ids, budget_fraction=budget_fraction, f1=f1, rule=best)
        model.update_card(version, CardUpdate(validation=figures))
    typer.echo(f"validation F1 by rule (calibrated): {f1}; sessions default to {best}")
    for name, choice in (("prior", fitted.prior), ("posterior", fitted.posterior)):
        held = ", ".join(f"{m} {v['nll']:.4f}/{v['ece_floor']:.3f}" for m, v in choice.held_out.items())
        typer.echo(
            f"{name}: {choice.calibration.method} {choice.calibration.params} (held-out log loss/ECE>=0.1: {held})"
        )


@app.command("check")
def check(
    scenes: int = typer.Option(20, min=1, help="test scenes per room type (the first by id)"),
    budget_fraction: float = typer.Option(0.2),
    out: Path | None = typer.Option(None, help="also write the figures as JSON here"),
) -> None:
    """What a robot gets: test scenes of each room type through robot sessions with the served models;
    mean F1 and ECE of the prior and the posterior (beliefs >= 0.1, and all entries)."""
    rows = []
    with _client() as model, _env() as env:
        for room in ROOM_TYPES:
            rows.append(calibration.check(env, model, room, scenes, budget_fraction))
            r = rows[-1]
            typer.echo(
                f"{room:<12} F1 {r.f1:.3f}  ECE>=0.1 prior {r.ece_prior:.3f} posterior {r.ece_posterior:.3f}  "
                f"(all entries {r.ece_prior_all:.4f} / {r.ece_posterior_all:.4f})  {', '.join(r.versions)}"
            )
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        command = f"ifr model check --scenes {scenes} --budget-fraction {budget_fraction}"
        document = {
            "command": command,
            "measured_at": time.strftime("%Y-%m-%dT%H:%MZ", time.gmtime()),
            "code_version": code_version(),
            "budget_fraction": budget_fraction,
            "rooms": [asdict(r) for r in rows],
        }
        out.write_text(json.dumps(document, indent=1) + "\n")
