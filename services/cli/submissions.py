"""``ifr submit``, ``ifr submissions``, ``ifr leaderboard`` (remote evaluation, as a participant) and
``ifr evaluate`` (the dev phase on one's own stack, with the evaluator's code). The first three call the
evaluator service (``IFR_EVALUATOR_URL``, else the local stack's address of it).

The participant's token comes from ``--token`` or ``IFR_TOKEN``; on a machine with a local stack
(`make up`) a participant token for subject ``$USER`` is minted with the stack's secret instead."""

from __future__ import annotations

import asyncio
import getpass
import json
import time

import typer

from services.cli.context import environment, service_urls
from services.common.auth import issue_token
from services.common.clients.env import AsyncEnvClient
from services.common.clients.evaluator import EvaluatorClient
from services.common.errors import ApiError
from services.common.schemas.submissions import (
    TERMINAL_SUBMISSION_STATES,
    Leaderboard,
    RoomScores,
    Submission,
    SubmissionCreate,
)
from services.evaluator.addresses import AddressRefused, AllowedAddresses
from services.evaluator.leaderboard import column_label
from services.evaluator.phases import ROOM_TYPES, PhaseConfig

TOKEN_HELP = "participant token (default: IFR_TOKEN, else one minted with the local stack's secret)"


def _token(token: str | None, scope: str = "participant") -> str:
    env = environment()
    token = token or env.get("IFR_TOKEN")
    if token:
        return token
    secret = env.get("IFR_AUTH_SECRET")
    if not secret:
        typer.echo("no token: pass --token or set IFR_TOKEN (or run `make up` for a local stack)", err=True)
        raise typer.Exit(2)
    return issue_token(secret, getpass.getuser(), [scope], ttl_seconds=86400)


def _evaluator(token: str | None) -> EvaluatorClient:
    return EvaluatorClient(service_urls()["evaluator"], token, timeout=60.0)


def _fail(exc: ApiError) -> typer.Exit:
    typer.echo(f"{exc.status} {exc.code}: {exc.message}", err=True)
    return typer.Exit(1)


def rooms_table(rooms: list[RoomScores]) -> str:
    lines = [f"{'room type':<12} {'budget':>6} {'scenes':>6} {'P':>6} {'R':>6} {'F1':>6} {'MCC':>6} {'inter.':>6}"]
    for r in rooms:
        lines.append(
            f"{r.room_type:<12} {r.budget * 100:>5g}% {r.scenes:>6} {r.precision:>6.3f} {r.recall:>6.3f} "
            f"{r.f1:>6.3f} {r.mcc:>6.3f} {r.mean_interactions:>6.2f}"
        )
    return "\n".join(lines)


def _report(submission: Submission, as_json: bool) -> None:
    if as_json:
        typer.echo(submission.model_dump_json(indent=2))
        return
    failure = f" ({submission.failure.category}: {submission.failure.message})" if submission.failure else ""
    queued = f", {submission.queue_ahead} ahead in the queue" if submission.queue_ahead is not None else ""
    cancelling = ", cancel requested (it ends at its next task)" if submission.cancel_requested else ""
    typer.echo(
        f"{submission.submission_id} [{submission.phase}, {submission.mode}] {submission.name}: "
        f"{submission.status}{failure}{queued}{cancelling}; tasks {submission.tasks_done}/{submission.tasks_total}"
    )
    for error in submission.step_errors[:5]:
        typer.echo(f"  failed step (task {error.task}, step {error.step}): {error.reason}")
    if submission.failure is not None:
        if submission.failure.last_policy_error:
            typer.echo(f"  your policy's last refused answer: {submission.failure.last_policy_error}")
        typer.echo(f"  what to do: {submission.failure.what_to_do}")
    if submission.results:
        typer.echo(rooms_table(submission.results))


def submit(
    policy_url: str = typer.Option(..., help="base URL of your policy server (policy_server mode)"),
    name: str = typer.Option(..., help="the method's name on the leaderboard"),
    phase: str = typer.Option("dev", help="dev | test"),
    encoding: str = typer.Option("json", help="json | binary: how observations are sent to the policy"),
    submission_id: str | None = typer.Option(None, help="client-chosen id (resubmitting returns the same)"),
    wait: bool = typer.Option(True, help="wait until it has finished or failed"),
    token: str | None = typer.Option(None, help=TOKEN_HELP),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Submit a policy server for evaluation on a phase's scenes (client-driven mode: see the README)."""
    try:
        request = SubmissionCreate.model_validate(
            dict(
                phase=phase,
                mode="policy_server",
                name=name,
                policy_url=policy_url,
                encoding=encoding,
                submission_id=submission_id,
            )
        )
    except ValueError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from None
    with _evaluator(_token(token)) as client:
        try:
            submission = client.submit(request)
            typer.echo(f"submission {submission.submission_id}: {submission.status}", err=True)
            said = None
            while wait and submission.status not in TERMINAL_SUBMISSION_STATES:
                time.sleep(1.0)
                submission = client.submission(submission.submission_id)
                state = (submission.status, submission.queue_ahead, submission.tasks_done)
                if state != said:  # what changed: queued and behind how many, then progress
                    said = state
                    ahead = f", {submission.queue_ahead} ahead" if submission.queue_ahead is not None else ""
                    typer.echo(
                        f"  {submission.status}{ahead}; tasks {submission.tasks_done}/{submission.tasks_total}",
                        err=True,
                    )
        except ApiError as exc:
            raise _fail(exc) from None
    _report(submission, as_json)
    raise typer.Exit(1 if submission.status == "failed" else 0)


def submissions(
    submission_id: str | None = typer.Argument(None, help="one submission; default: your newest ones"),
    token: str | None = typer.Option(None, help=TOKEN_HELP),
    as_json: bool = typer.Option(False, "--json"),
    limit: int = typer.Option(20),
) -> None:
    """Your submissions (status, failure category, per-room results)."""
    with _evaluator(_token(token)) as client:
        try:
            if submission_id:
                _report(client.submission(submission_id), as_json)
                return
            page = client.submissions(limit=limit)
        except ApiError as exc:
            raise _fail(exc) from None
    if as_json:
        typer.echo(page.model_dump_json(indent=2))
        return
    for s in page.items:
        failure = f" {s.failure.category}" if s.failure else ""
        typer.echo(f"{s.submission_id}  {s.phase:<4} {s.mode:<13} {s.status:<9}{failure}  {s.name}")


def cancel(
    submission_id: str = typer.Argument(..., help="your submission"),
    token: str | None = typer.Option(None, help=TOKEN_HELP),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Cancel your submission: a queued one ends at once and gives its quota slot back; a running one ends
    at its next task and keeps the slot (it has seen hidden scenes)."""
    with _evaluator(_token(token)) as client:
        try:
            submission = client.cancel(submission_id)
        except ApiError as exc:
            raise _fail(exc) from None
    _report(submission, as_json)


def board_table(board: Leaderboard, columns: list[str]) -> str:
    heads = "".join(f"{column_label(c):>16}" for c in columns)
    lines = [f"{'#':>3} {'method':<24} {'participant':<16}{heads}"]
    for e in board.items:
        values = "".join(f"{e.scores.get(c, float('nan')):>16.3f}" for c in columns)
        lines.append(f"{e.rank:>3} {e.name[:24]:<24} {e.participant[:16]:<16}{values}  {e.submission_id}")
    return "\n".join(lines)


def leaderboard(
    phase: str = typer.Option("dev", help="dev | test"),
    sort: str | None = typer.Option(None, help="a column, e.g. f1@0.2 (default), mcc@0.1, name"),
    order: str | None = typer.Option(None, help="asc | desc (default: best first)"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """A phase's leaderboard (public); the page is at <evaluator>/leaderboard?phase=..."""
    with _evaluator(None) as client:
        try:
            board = client.leaderboard(phase, sort, order)
        except ApiError as exc:
            raise _fail(exc) from None
    if as_json:
        typer.echo(board.model_dump_json(indent=2))
        return
    shown = [c for c in board.columns if c.split("@")[0] in {"f1", "mcc"}]
    typer.echo(f"{phase} phase, by {board.sort} {board.order}; page: {client.base_url}/leaderboard?phase={phase}")
    typer.echo(board_table(board, shown))


def evaluate(
    policy_url: str = typer.Option(..., help="your policy server, e.g. http://127.0.0.1:9100"),
    room_type: list[str] = typer.Option(list(ROOM_TYPES), "--room-type", help="repeat for several"),
    scenes: int = typer.Option(5, help="dev scenes per room type (the dev phase's default)"),
    budgets: str = typer.Option("0.1,0.2", help="budget fractions"),
    encoding: str = typer.Option("json", help="json | binary"),
    call_timeout: float = typer.Option(10.0, help="seconds per call, as the evaluator's default"),
    allow: str = typer.Option("127.0.0.0/8,::1/128", help="networks the policy server may be on"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Play the dev phase against a policy server on your own stack, with the evaluator's code."""
    from tqdm import tqdm

    from services.evaluator.local import evaluate_locally

    token = _token(None, scope="evaluator")  # scoring reads the ground truth of the (public) dev scenes
    phase = PhaseConfig("dev", tuple(room_type), scenes, tuple(float(b) for b in budgets.split(",")), 0, None)
    bar = tqdm(unit="task", disable=as_json)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.refresh()

    async def run():  # noqa: ANN202
        env = AsyncEnvClient(service_urls()["env"], token, timeout=120.0)
        try:
            return await evaluate_locally(
                policy_url,
                env,
                phase,
                allowed=AllowedAddresses(allow.split(",")),
                call_timeout_s=call_timeout,
                encoding=encoding,
                progress=progress,
            )
        finally:
            await env.aclose()

    try:
        rooms, scores, errors = asyncio.run(run())
    except AddressRefused as exc:
        typer.echo(f"policy_url refused: {exc}", err=True)
        raise typer.Exit(2) from None
    except Exception as exc:  # noqa: BLE001 - one line, not a traceback
        typer.echo(f"evaluation failed: {exc.__class__.__name__}: {exc}", err=True)
        raise typer.Exit(1) from None
    finally:
        bar.close()
    if as_json:
        typer.echo(json.dumps({"rooms": [r.model_dump() for r in rooms], "scores": scores, "errors": errors}))
        return
    typer.echo(rooms_table(rooms))
    typer.echo("  ".join(f"{k} {v:.3f}" for k, v in scores.items() if k.split("@")[0] in {"f1", "mcc"}))
    for error in errors[:10]:
        typer.echo(f"failed step: {error}")
