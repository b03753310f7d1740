"""`ifr demo`: the first test scene of each room type end to end through the running stack, the way a
robot would use it (the scenes are fixed, not chosen for their score), then a short live run.

The model service proposes the object to touch (the uncertainty rule), the env service performs the
interaction and reveals the row, the model service updates its posterior; at the end the graph is
scored against the ground truth (which only the evaluator token of this command may read)."""

from __future__ import annotations

import time
from pathlib import Path

import httpx
import numpy as np
import typer

from services.cli.context import environment, service_urls
from services.cli.run import follow, queued
from services.common.auth import issue_token
from services.common.budget import DEFAULT_BUDGET_FRACTION
from services.common.clients.env import EnvClient
from services.common.clients.episode import SyncEpisodeSession, play_sync
from services.common.clients.model import ModelClient
from services.common.clients.orchestrator import OrchestratorClient
from services.common.errors import ApiError
from services.common.schemas.runs import RunRequest
from services.common.scoring import Scores, score_graph


def _line(name: str, s: Scores) -> str:
    return f"{name:<34}{s.precision:>10.3f}{s.recall:>8.3f}{s.f1:>8.3f}{s.mcc:>8.3f}{s.predicted:>7}/{s.actual}"


ROOM_TYPES = ("bathroom", "bedroom", "kitchen", "living_room")


def demo(
    scene_id: str | None = typer.Option(
        None, help="play this scene only (default: the first test scene of each room type)"
    ),
    budget_fraction: float = typer.Option(
        DEFAULT_BUDGET_FRACTION, help="interactions allowed, as a fraction of the objects"
    ),
    out: Path = typer.Option(Path("var/demo"), help="where the scene picture goes"),
    live: bool = typer.Option(True, help="also run a short live explore-train run on bathroom training scenes"),
    live_interactions: int = typer.Option(300, min=10, help="interactions of the live run"),
    test_scenes: int = typer.Option(10, min=1, help="bathroom test scenes scored before and after the live run"),
) -> None:
    """(1) the first test scene of each room type played like a robot with the served models (each room
    type's specialist where there is one), next to the random init; (2) a short live explore-train run,
    with bathroom test F1 before and after it."""
    env_vars = environment()
    secret = env_vars.get("IFR_AUTH_SECRET")
    if not secret:
        typer.echo("no IFR_AUTH_SECRET (environment or var/stack.env): run `make up` first", err=True)
        raise typer.Exit(2)
    token = issue_token(secret, "demo", ["evaluator"], ttl_seconds=3600)
    urls = service_urls()
    try:
        with EnvClient(urls["env"], token) as env, ModelClient(urls["model"], token, timeout=120) as model:
            scenes = (
                [scene_id]
                if scene_id
                else [env.list_scenes(split="test", room_type=room, limit=1).items[0].scene_id for room in ROOM_TYPES]
            )
            _, init = _versions(model)
            typer.echo(f"(1) {len(scenes)} test scene(s) through robot sessions with the served models")
            served = [_play(env, model, s, budget_fraction, None, verbose=True) for s in scenes]
            if init is not None:
                baseline = [_play(env, model, s, budget_fraction, init, verbose=False, report=False) for s in scenes]
                typer.echo(_line(f"random init {init}: mean", _mean(baseline)))
            typer.echo(_line(f"served models: mean of {len(scenes)}", _mean(served)))
            if live:
                with OrchestratorClient(urls["orchestrator"], token, timeout=60) as orchestrator:
                    _live_run(env, model, orchestrator, live_interactions, test_scenes, budget_fraction)
    except ApiError as exc:
        typer.echo(f"demo failed: {exc}", err=True)
        raise typer.Exit(1) from None
    except httpx.TransportError as exc:
        typer.echo(f"the stack does not answer ({exc.__class__.__name__}): start it with `make up`", err=True)
        raise typer.Exit(1) from None
    _picture(scenes[0], out, env_vars)


def _mean(scores: list[Scores]) -> Scores:
    """The mean of each figure (counts summed)."""
    return Scores(
        precision=float(np.mean([s.precision for s in scores])),
        recall=float(np.mean([s.recall for s in scores])),
        f1=float(np.mean([s.f1 for s in scores])),
        mcc=float(np.mean([s.mcc for s in scores])),
        true_positives=sum(s.true_positives for s in scores),
        predicted=sum(s.predicted for s in scores),
        actual=sum(s.actual for s in scores),
    )


def _versions(model: ModelClient) -> tuple[str, str | None]:
    """The served version and the newest random init of the store (the baseline), if any."""
    versions = model.models(limit=500).items
    served = next(v for v in versions if v.promoted)
    inits = [v for v in versions if not v.trained and v.version != served.version]
    return served.version, (inits[-1].version if inits else None)


def _play(
    env: EnvClient,
    model: ModelClient,
    scene_id: str,
    budget_fraction: float,
    version: str | None,
    verbose: bool,
    report: bool = True,
) -> Scores:
    """One scene through a robot session pinned to ``version`` (None: the served model for the scene's
    room type); the score after adaptation. ``verbose`` prints every touch, ``report`` the prior's and
    the posterior's scores."""
    truth = env.ground_truth(scene_id)
    session = model.create_session(scene_id=scene_id, budget_fraction=budget_fraction, model_version=version)
    prior = np.asarray(session.belief) > 0.5
    categories = {o.id: o.category for o in truth.objects}
    robot = [session]  # the robot session picks; its latest answer

    def pick(_: SyncEpisodeSession) -> int | None:
        return None if robot[-1].stop else robot[-1].next_object

    def on_step(i: int, changed: list[int]) -> None:
        if verbose:
            typer.echo(
                f"  touch {i:>3} ({categories[i]:<16}) uncertainty {robot[-1].uncertainty:.3f} -> changed "
                + (", ".join(f"{j} ({categories[j]})" for j in changed) or "nothing")
            )
        robot.append(model.observe(robot[-1].session_id, i, changed))

    with SyncEpisodeSession.open(env, scene_id, budget_fraction=budget_fraction) as episode:
        if verbose:
            typer.echo(
                f"scene {scene_id}: {truth.num_objects} objects, {len(truth.relations)} relations; "
                f"budget {episode.budget}; model {session.model_version} ({session.route}, trained: {session.trained})"
            )
            if not session.trained:
                typer.echo("  warning: this model is a random init (trained: false): train one (`ifr run start`)")
        play_sync(episode, pick, on_step)
    session = robot[-1]
    adjacency = np.asarray(truth.adjacency)
    after = score_graph(np.asarray(session.graph), adjacency)
    if verbose:
        typer.echo(f"stopped: {session.reason} after {session.steps} interactions")
        typer.echo(f"{'':<34}{'precision':>10}{'recall':>8}{'F1':>8}{'MCC':>8}  pred/true")
    if report:
        label = "trained" if session.trained else "random init"
        typer.echo(_line(f"{label}: prior only (R^s > 0.5)", score_graph(prior, adjacency)))
        typer.echo(_line(f"{label}: after {session.steps} interactions", after))
    return after


def _live_run(
    env: EnvClient,
    model: ModelClient,
    orchestrator: OrchestratorClient,
    interactions: int,
    test_scenes: int,
    budget_fraction: float,
) -> None:
    """A one-loop run from a random init of the CPU preset that leaves the served model alone."""
    typer.echo(f"(2) a live explore-train run: {interactions} interactions on bathroom training scenes")
    request = RunRequest(
        run_id=f"demo-{int(time.time())}",
        room_types=["bathroom"],
        loops=1,
        interactions_per_loop=interactions,
        net_preset="cpu",
        promote=False,
        validation_scenes=5,
    )
    started = orchestrator.start_run(request)
    if (waiting := queued(started)) and started.queue_position:
        # runs execute a few at a time (IFR_ORCH_RUN_CONCURRENCY): this one waits behind earlier ones
        typer.echo(f"run {started.run_id}: {waiting}; `ifr run list --active` shows them, `ifr run stop ID` stops one")
    status = follow(orchestrator, started.run_id)
    if status.status != "SUCCEEDED" or status.model_version is None:
        # a run that did not succeed is the orchestrator's verdict, not an HTTP error: say it, exit 1
        typer.echo(f"demo failed: run {status.run_id} ended {status.status}: {status.message}", err=True)
        raise typer.Exit(1)
    first = status.loops[0]
    typer.echo(
        f"run {status.run_id}: explore {first.explore_s:.0f} s, train {first.train_s:.0f} s, "
        f"update {first.update_s:.0f} s; version {status.model_version}"
    )
    scenes = [s.scene_id for s in env.list_scenes(split="test", room_type="bathroom", limit=test_scenes).items]
    _, init = _versions(model)
    typer.echo(f"mean over {len(scenes)} bathroom test scenes, budget {budget_fraction:.0%} of the objects:")
    for name, version in (("before (random init)", init), ("after the live run", status.model_version)):
        if version is None:
            continue
        scores = [_play(env, model, s, budget_fraction, version, verbose=False, report=False) for s in scenes]
        f1 = float(np.mean([s.f1 for s in scores]))
        mcc = float(np.mean([s.mcc for s in scores]))
        typer.echo(f"  {name:<22} F1 {f1:.3f}  MCC {mcc:.3f}   ({version})")


def _picture(scene_id: str, out: Path, env_vars: dict[str, str]) -> None:
    from services.env.benchmark.render import render_scene
    from services.env.benchmark.store import BenchmarkStore

    store = BenchmarkStore(env_vars.get("IFR_DATA_DIR", str(Path("var") / "data")))
    path = render_scene(store.load(scene_id), out / f"{scene_id}.png")
    typer.echo(f"picture of the scene and its true relations: {path}")
