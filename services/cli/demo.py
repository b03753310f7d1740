"""`ifr demo`: one test scene end to end through the running stack, the way a robot would use it.

The model service proposes the object to touch (the uncertainty rule), the env service performs the
interaction and reveals the row, the model service updates its posterior; at the end the graph is
scored against the ground truth (which only the evaluator token of this command may read)."""

from __future__ import annotations

from pathlib import Path

import httpx
import numpy as np
import typer

from services.cli.context import environment, service_urls
from services.common.auth import issue_token
from services.common.budget import DEFAULT_BUDGET_FRACTION
from services.common.clients.env import EnvClient
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.common.scoring import Scores, score_graph


def _line(name: str, s: Scores) -> str:
    return f"{name:<28}{s.precision:>10.3f}{s.recall:>8.3f}{s.f1:>8.3f}{s.mcc:>8.3f}{s.predicted:>7}/{s.actual}"


def demo(
    scene_id: str | None = typer.Option(None, help="default: the first bedroom test scene"),
    budget_fraction: float = typer.Option(
        DEFAULT_BUDGET_FRACTION, help="interactions allowed, as a fraction of the objects"
    ),
    out: Path = typer.Option(Path("var/demo"), help="where the scene picture goes"),
) -> None:
    env_vars = environment()
    secret = env_vars.get("IFR_AUTH_SECRET")
    if not secret:
        typer.echo("no IFR_AUTH_SECRET (environment or var/stack.env): run `make up` first", err=True)
        raise typer.Exit(2)
    token = issue_token(secret, "demo", ["evaluator"], ttl_seconds=3600)
    urls = service_urls()
    try:
        with EnvClient(urls["env"], token) as env, ModelClient(urls["model"], token, timeout=120) as model:
            scene_id = scene_id or env.list_scenes(split="test", room_type="bedroom", limit=1).items[0].scene_id
            _play(env, model, scene_id, budget_fraction)
    except ApiError as exc:
        typer.echo(f"demo failed: {exc}", err=True)
        raise typer.Exit(1) from None
    except httpx.TransportError as exc:
        typer.echo(f"the stack does not answer at {urls['env']} and {urls['model']} ({exc.__class__.__name__}): "
                   "start it with `make up`", err=True)
        raise typer.Exit(1) from None
    _picture(scene_id, out, env_vars)


def _play(env: EnvClient, model: ModelClient, scene_id: str, budget_fraction: float) -> None:
    truth = env.ground_truth(scene_id)
    session = model.create_session(scene_id=scene_id, budget_fraction=budget_fraction)
    prior = np.asarray(session.belief) > 0.5
    episode = env.create_episode(scene_id, budget_fraction=budget_fraction)
    typer.echo(
        f"scene {scene_id}: {truth.num_objects} objects, {len(truth.relations)} relations; "
        f"budget {episode.budget}; model {session.model_version} (trained: {session.trained})"
    )
    categories = {o.id: o.category for o in truth.objects}
    while not session.stop and session.next_object is not None:
        i = session.next_object
        result = env.interact(episode.episode_id, i)
        changed = [c.object_id for c in result.changed]
        typer.echo(
            f"  touch {i:>3} ({categories[i]:<16}) uncertainty {session.uncertainty:.3f} -> changed "
            + (", ".join(f"{j} ({categories[j]})" for j in changed) or "nothing")
        )
        session = model.observe(session.session_id, i, changed)
    typer.echo(f"stopped: {session.reason} after {session.steps} interactions")
    adjacency = np.asarray(truth.adjacency)
    typer.echo(f"{'':<28}{'precision':>10}{'recall':>8}{'F1':>8}{'MCC':>8}  pred/true")
    typer.echo(_line("prior only (R^s > 0.5)", score_graph(prior, adjacency)))
    typer.echo(_line(f"after adaptation (R > {session.tau})", score_graph(np.asarray(session.graph), adjacency)))
    if not session.trained:
        typer.echo("the model is randomly initialised: train one with a job on replay data (POST /v1/jobs)")
    env.close_episode(episode.episode_id)


def _picture(scene_id: str, out: Path, env_vars: dict[str, str]) -> None:
    from services.env.benchmark.render import render_scene
    from services.env.benchmark.store import BenchmarkStore

    store = BenchmarkStore(env_vars.get("IFR_DATA_DIR", str(Path("var") / "data")))
    path = render_scene(store.load(scene_id), out / f"{scene_id}.png")
    typer.echo(f"picture of the scene and its true relations: {path}")
