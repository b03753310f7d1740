"""`ifr token issue`: mint an access token with the stack's secret (participant, evaluator, admin)."""

from __future__ import annotations

import typer

from services.cli.context import environment
from services.common.auth import issue_token

app = typer.Typer(help="Access tokens.", no_args_is_help=True)


@app.command("issue")
def issue(
    subject: str = typer.Option(..., help="who the token is for (owner of its episodes and sessions)"),
    scope: list[str] = typer.Option(["participant"], help="participant, evaluator or admin; repeatable"),
    ttl: float = typer.Option(0.0, help="lifetime in seconds; 0 = no expiry"),
) -> None:
    secret = environment().get("IFR_AUTH_SECRET")
    if not secret:
        typer.echo("no IFR_AUTH_SECRET in the environment or var/stack.env (run `make up` first)", err=True)
        raise typer.Exit(2)
    try:
        typer.echo(issue_token(secret, subject, scope, ttl or None))
    except ValueError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from None
