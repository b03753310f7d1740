"""`ifr up` / `ifr down` / `ifr logs`: the local stack (what `make up/down/logs` call)."""

from __future__ import annotations

import subprocess

import typer

from services.cli.context import local_stack
from services.stack.local import SERVICES


def up(timeout: float = typer.Option(60.0, help="seconds to wait for readiness")) -> None:
    """Start Redis and the four services as local processes and wait until all are ready."""
    stack = local_stack()
    try:
        urls = stack.up(timeout=timeout)
    except RuntimeError as exc:
        typer.echo(f"stack did not come up: {exc}", err=True)
        typer.echo("`make logs` shows every log; `make down` stops what was started", err=True)
        raise typer.Exit(1) from None
    for name, url in urls.items():
        typer.echo(f"{name:<13}{url}   (docs: {url}/docs)")
    typer.echo(f"logs: {stack.root / 'log'}   secrets: {stack.secrets_path}")


def down() -> None:
    """Stop exactly the processes `up` started (by pid)."""
    stopped = local_stack().down()
    typer.echo("stopped: " + (", ".join(stopped) if stopped else "nothing was running"))


def logs(
    follow: bool = typer.Option(False, "--follow", "-f"),
    lines: int = typer.Option(50, "--lines", "-n"),
) -> None:
    """The tail of every log of the local stack."""
    stack = local_stack()
    paths = [stack.log_path(n) for n in SERVICES] + [stack.root / "redis" / "redis.log"]
    existing = [str(p) for p in paths if p.exists()]
    if not existing:
        typer.echo("no logs yet: run `make up` first", err=True)
        raise typer.Exit(1)
    subprocess.run(["tail", "-n", str(lines), *(["-F"] if follow else []), *existing], check=False)
