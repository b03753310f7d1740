"""The `ifr` command. Sub-commands live in their own modules; this file only assembles them."""

from __future__ import annotations

import typer

from services.cli import stack, status, tokens

app = typer.Typer(help="IFR-Explore: environment, model and orchestrator services.", no_args_is_help=True)
app.command("status")(status.status)
app.command("up")(stack.up)
app.command("down")(stack.down)
app.command("logs")(stack.logs)
app.add_typer(tokens.app, name="token")

try:  # the benchmark commands (`ifr data ...`) arrive with the generator
    from services.cli.data import app as data_app

    app.add_typer(data_app, name="data")
except ImportError:
    pass

if __name__ == "__main__":
    app()
