"""`ifr token issue` mints an access token with the stack's secret; `ifr token revoke` refuses one
before it expires. Both work from any directory given ``IFR_AUTH_SECRET`` or ``--secret-file``."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import NoReturn

import typer
from redis.exceptions import RedisClusterException, RedisError

from services.cli.context import environment, stack_root
from services.common.auth import DEFAULT_TTL_S, RevokedTokens, TokenLimits, issue_token, token_id
from services.common.redis_client import open_redis
from services.stack.local import LocalStack, load_env_file

app = typer.Typer(help="Access tokens.", no_args_is_help=True)


def _secret(secret_file: Path | None) -> str:
    if secret_file is not None:
        if not secret_file.exists():
            _fail(f"no secret file {secret_file}")
        values = load_env_file(secret_file)
        return values.get("IFR_AUTH_SECRET") or secret_file.read_text().strip()
    secret = environment().get("IFR_AUTH_SECRET")
    if not secret:
        _fail(
            f"no IFR_AUTH_SECRET in the environment or {stack_root() / 'stack.env'}: run `make up`, "
            "or give --secret-file"
        )
    return secret


def _fail(message: str) -> NoReturn:
    typer.echo(message, err=True)
    raise typer.Exit(2)


@app.command("issue")
def issue(
    subject: str = typer.Option(..., help="who the token is for (owner of its episodes and sessions)"),
    scope: list[str] = typer.Option(["participant"], help="participant, evaluator or admin; repeatable"),
    ttl: float = typer.Option(
        0.0,
        help="lifetime in seconds; 0 = the default of the scope "
        f"(participant {DEFAULT_TTL_S['participant'] / 86400:g} d, evaluator {DEFAULT_TTL_S['evaluator'] / 86400:g} d, "
        f"admin {DEFAULT_TTL_S['admin'] / 86400:g} d)",
    ),
    secret_file: Path | None = typer.Option(None, help="env file with IFR_AUTH_SECRET (or the bare secret)"),
    inference_per_minute: float = typer.Option(
        0.0, help="this token's own model-inference rate (per minute) instead of the service's; 0 = the service's"
    ),
    inference_burst: int = typer.Option(
        0, help="with --inference-per-minute: its burst (default: a second's worth, >= 20)"
    ),
    inference_in_flight: int = typer.Option(0, help="with --inference-per-minute: requests at a time (default 8)"),
) -> None:
    """Print a token on stdout; its id (for `ifr token revoke`) and expiry go to stderr. A token for training
    through the gym env (many steps, one user) takes its own inference limits, e.g. --inference-per-minute 60000."""
    secret = _secret(secret_file)
    limits = None
    if inference_per_minute > 0:
        burst = inference_burst or max(20, int(inference_per_minute / 60))
        limits = TokenLimits(inference_per_minute, burst, inference_in_flight or 8)
    elif inference_burst or inference_in_flight:
        _fail("--inference-burst and --inference-in-flight go with --inference-per-minute")
    try:
        token = issue_token(secret, subject, scope, ttl or None, limits)
    except ValueError as exc:
        _fail(str(exc))
    typer.echo(token)
    typer.echo(f"token id {token_id(token)}", err=True)


@app.command("revoke")
def revoke(token_or_id: str = typer.Argument(..., help="the token itself, or its id")) -> None:
    """Refuse a token from now on (every service picks it up within a few seconds)."""
    jti = token_id(token_or_id) if token_or_id.startswith("ifr1.") else token_or_id
    if not jti:
        _fail("that is not a token or a token id")
    url = environment().get("IFR_REDIS_URL")
    if url is None:
        if not (stack_root() / "stack.env").exists():
            _fail("no stack here: run `make up`, or set IFR_REDIS_URL to the services' Redis")
        url = LocalStack(stack_root()).redis().url

    async def write() -> None:
        redis = open_redis(url)
        try:
            await RevokedTokens.revoke(redis, jti, time.time() + max(DEFAULT_TTL_S.values()))
        finally:
            await redis.aclose()

    try:
        asyncio.run(write())
    except (OSError, RedisError, RedisClusterException) as exc:
        _fail(f"cannot reach the stack's Redis ({exc.__class__.__name__}): run `make up`, or set IFR_REDIS_URL")
    typer.echo(f"revoked {jti}")
