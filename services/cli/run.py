"""``ifr run start|status|list|logs|stop``: explore-train runs on the orchestrator, with a progress bar
over the run's interactions (loops x interactions per loop); a run waiting for a worker says so ("queued,
N ahead") instead of showing an empty bar. The command mints an evaluator token with the stack's secret,
like ``ifr demo``."""

from __future__ import annotations

import time

import typer
from tqdm import tqdm

from services.cli.context import environment, service_urls
from services.common.auth import issue_token
from services.common.clients.orchestrator import OrchestratorClient
from services.common.errors import ApiError
from services.common.schemas.runs import TERMINAL_RUN_STATES, RunRequest, RunStatus

app = typer.Typer(help="Explore-train runs (PPO exploration, then BR/SR training, per loop).", no_args_is_help=True)


def _client(admin: bool = False) -> OrchestratorClient:
    secret = environment().get("IFR_AUTH_SECRET")
    if not secret:
        typer.echo("no IFR_AUTH_SECRET (environment or var/stack.env): run `make up` first", err=True)
        raise typer.Exit(2)
    scopes = ["evaluator", "admin"] if admin else ["evaluator"]
    return OrchestratorClient(service_urls()["orchestrator"], issue_token(secret, "cli", scopes, ttl_seconds=86400))


def _line(status: RunStatus) -> str:
    f1 = f"{status.validation_f1:.3f}" if status.validation_f1 is not None else "-"
    base = f"{status.baseline_f1:.3f}" if status.baseline_f1 is not None else "-"
    return f"loop {status.loop + 1}/{status.request.loops} {status.phase}, val F1 {f1} (start {base})"


def _done_interactions(status: RunStatus) -> int:
    finished = sum(s.interactions for s in status.loops if s.loop < status.loop)
    return finished + status.interactions_spent  # the loop in progress keeps its count after EXPLORE


def queued(status: RunStatus) -> str | None:
    """While the run waits for a worker, "queued, N ahead" (N: the active runs before it); else None."""
    if status.queue_position is not None:
        return f"queued, {status.queue_position} ahead"
    return "queued" if status.status == "PENDING" else None


def follow(client: OrchestratorClient, run_id: str, poll_s: float = 1.0) -> RunStatus:
    """A progress bar until the run ends (a line each time its place in the queue changes); returns
    its last status."""
    status = client.run(run_id)
    total = status.request.loops * status.request.interactions_per_loop
    said: str | None = None
    with tqdm(total=total, unit="interaction", desc=run_id) as bar:
        while True:
            waiting = queued(status)
            if waiting != said and (said or status.queue_position) and status.status not in TERMINAL_RUN_STATES:
                bar.write(f"run {run_id}: {waiting or 'started'}")  # nothing for a run that starts at once
                said = waiting
            bar.n = min(total, _done_interactions(status))
            bar.set_postfix_str(waiting or _line(status))
            bar.refresh()
            if status.status in TERMINAL_RUN_STATES:
                return status
            time.sleep(poll_s)
            status = client.run(run_id)


def _report(status: RunStatus, as_json: bool) -> None:
    if as_json:
        typer.echo(status.model_dump_json(indent=2))
        return
    waiting = f" ({w})" if (w := queued(status)) else ""
    message = f" - {status.message}" if status.message else ""
    typer.echo(f"{status.run_id}: {status.status}{waiting}{message}; {_line(status)}")
    eta = f", ETA {status.eta_s:.0f} s" if status.eta_s is not None and status.status == "RUNNING" else ""
    typer.echo(f"interactions {status.interactions_total} so far{eta}; model {status.model_version}")
    for s in status.loops:
        f1 = f"{s.validation_f1:.3f}" if s.validation_f1 is not None else "-"
        typer.echo(
            f"  loop {s.loop}: {s.interactions} interactions in {s.scenes} scenes, "
            f"mean reward {s.mean_reward:.3f}, val F1 {f1}"
        )


@app.command("start")
def start(
    room_type: list[str] = typer.Option(["bathroom"], "--room-type", help="repeat for several room types"),
    loops: int = typer.Option(5),
    interactions: int = typer.Option(1000, help="interactions per loop, over the training scenes"),
    policy: str = typer.Option("ppo", help="ppo | random"),
    ppo_setting: str = typer.Option("release", help="release (discount 0, no entropy, 10% random) | gae"),
    seed: int = typer.Option(0),
    net_preset: str | None = typer.Option(
        None, help="train from a random init of this preset (loop 0 still explores with --base-version)"
    ),
    base_version: str | None = typer.Option(
        None,
        help="model version loop 0 explores with (default: the served one); a run from scratch names "
        "the store's random init here (`ifr`-started stores keep one: GET /v1/models)",
    ),
    epochs: int = typer.Option(8),
    precision: str = typer.Option("auto", help="auto | float32 | bfloat16 (auto: bfloat16 where the CPU has it)"),
    train_workers: int = typer.Option(
        1, help="BR training on this many Ray Train workers (needs a Ray cluster: ifr cluster up)"
    ),
    run_id: str | None = typer.Option(None, help="client-chosen id (idempotent)"),
    promote: str = typer.Option(
        "gate",
        help="gate: serve a loop's version only if it validates at least as well as the served one; "
        "force (admin): serve it whatever it scores; no: never serve it",
    ),
    wait: bool = typer.Option(True, help="show a progress bar until the run ends"),
) -> None:
    """Start an explore-train run."""
    try:
        request = RunRequest.model_validate(
            dict(
                run_id=run_id,
                room_types=room_type,
                loops=loops,
                interactions_per_loop=interactions,
                policy=policy,
                ppo_setting=ppo_setting,
                seed=seed,
                net_preset=net_preset,
                base_version=base_version,
                epochs=epochs,
                precision=precision,
                train_workers=train_workers,
                promote={"gate": True, "force": "force", "no": False}.get(promote, promote),
            )
        )
    except ValueError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from None
    with _client(admin=promote == "force") as client:
        status = client.start_run(request)
        waiting = f" ({w})" if (w := queued(status)) else ""
        typer.echo(f"run {status.run_id}: {status.status}{waiting}")
        if wait:
            status = follow(client, status.run_id)
            _report(status, False)
            raise typer.Exit(0 if status.status == "SUCCEEDED" else 1)


@app.command("status")
def status_(
    run_id: str, as_json: bool = typer.Option(False, "--json"), wait: bool = typer.Option(False, "--follow")
) -> None:
    """A run's state, loop, interactions, figures and ETA."""
    with _client() as client:
        try:
            status = follow(client, run_id) if wait else client.run(run_id)
        except ApiError as exc:
            typer.echo(exc.message, err=True)
            raise typer.Exit(1) from None
        _report(status, as_json)


@app.command("logs")
def logs(run_id: str) -> None:
    """A run's log lines."""
    with _client() as client:
        typer.echo(client.run_logs(run_id).logs)


@app.command("list")
def list_(
    active: bool = typer.Option(False, "--active", help="only the runs queued or running, in queue order"),
    limit: int = typer.Option(50, min=1, max=500),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Runs, newest first; with --active the ones queued or running, in the order they are taken up."""
    with _client() as client:
        page = client.runs(limit=limit, active=active)
    if as_json:
        typer.echo(page.model_dump_json(indent=2))
        return
    if not page.items:
        typer.echo("no active runs" if active else "no runs")
    for status in page.items:
        state = f"{status.status} ({w})" if (w := queued(status)) else status.status
        created = time.strftime("%Y-%m-%d %H:%M", time.localtime(status.created_at))
        typer.echo(
            f"{status.run_id:<28} {state:<24} {status.owner:<12} created {created}  {_line(status)}, "
            f"{status.interactions_total} interactions"
        )


@app.command("stop")
def stop(
    run_ids: list[str] = typer.Argument(None, help="the runs to stop", show_default=False),
    all_active: bool = typer.Option(False, "--all-active", help="also every run queued or running"),
) -> None:
    """Stop runs (idempotent): each ID given, and with --all-active every active run. Exit 1 if one
    could not be stopped (the others are stopped all the same)."""
    ids = list(run_ids or [])
    if not ids and not all_active:
        typer.echo("name the runs to stop, or --all-active", err=True)
        raise typer.Exit(2)
    failed = 0
    with _client() as client:
        if all_active:
            ids += [r.run_id for r in client.runs(limit=500, active=True).items if r.run_id not in ids]
        if not ids:
            typer.echo("no active runs")
        for run_id in ids:
            try:
                status = client.stop_run(run_id)
            except ApiError as exc:
                typer.echo(f"{run_id}: {exc.message}", err=True)
                failed += 1
                continue
            ended = status.status in TERMINAL_RUN_STATES and not status.stop_requested
            typer.echo(f"{run_id}: {status.status}" + (" (had ended)" if ended else ", stop requested"))
    if failed:
        raise typer.Exit(1)
