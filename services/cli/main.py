"""The `ifr` command. Sub-commands live in their own modules; this file only assembles them."""

from __future__ import annotations

import typer

from services.cli import cluster, demo, reproduce, stack, status, submissions, tokens
from services.cli.data import app as data_app
from services.cli.model import app as model_app
from services.cli.run import app as run_app

app = typer.Typer(help="IFR-Explore: environment, model and orchestrator services.", no_args_is_help=True)
app.command("status")(status.status)
app.command("up")(stack.up)
app.command("down")(stack.down)
app.command("logs")(stack.logs)
app.command("demo")(demo.demo)
app.command("reproduce")(reproduce.reproduce)
app.command("submit")(submissions.submit)
app.command("submissions")(submissions.submissions)
app.command("cancel")(submissions.cancel)
app.command("leaderboard")(submissions.leaderboard)
app.command("evaluate")(submissions.evaluate)
app.add_typer(tokens.app, name="token")

app.add_typer(data_app, name="data")
app.add_typer(run_app, name="run")
app.add_typer(model_app, name="model")
app.add_typer(cluster.app, name="cluster")

if __name__ == "__main__":
    app()
