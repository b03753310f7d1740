"""`ifr status`: which services are up and ready, and which model versions they serve."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

import httpx
import typer

from services.cli.context import service_urls


@dataclass
class ServiceState:
    name: str
    url: str
    alive: bool
    ready: bool
    reason: str | None = None
    info: dict[str, Any] = field(default_factory=dict)


def probe(name: str, url: str, timeout: float = 3.0) -> ServiceState:
    try:
        httpx.get(f"{url}/healthz", timeout=timeout).raise_for_status()
    except httpx.HTTPError as exc:
        return ServiceState(name, url, alive=False, ready=False, reason=f"unreachable ({exc.__class__.__name__})")
    try:
        response = httpx.get(f"{url}/readyz", timeout=timeout)
        body = response.json()
    except (httpx.HTTPError, ValueError) as exc:
        return ServiceState(name, url, alive=True, ready=False, reason=f"readiness unreadable: {exc}")
    if response.status_code == 200:
        return ServiceState(name, url, alive=True, ready=True, info=body.get("info", {}))
    reason = body.get("error", {}).get("message", response.text[:200])
    return ServiceState(name, url, alive=True, ready=False, reason=reason)


def status(as_json: bool = typer.Option(False, "--json", help="one JSON object instead of a table")) -> None:
    """Exit 0 when every service is ready, 1 otherwise (with the reason per service)."""
    states = [probe(name, url) for name, url in service_urls().items()]
    if as_json:
        typer.echo(json.dumps({s.name: asdict(s) for s in states}, indent=2))
    else:
        for s in states:
            mark = "ready" if s.ready else ("up, NOT ready" if s.alive else "DOWN")
            line = f"{s.name:<13}{s.url:<26}{mark}"
            if s.reason:
                line += f": {s.reason}"
            if s.info:
                line += "  " + " ".join(f"{k}={v}" for k, v in s.info.items())
            typer.echo(line)
        if not all(s.alive for s in states):
            typer.echo("some services are not running: start them with `make up` (or `docker compose up`)", err=True)
    raise typer.Exit(0 if all(s.ready for s in states) else 1)
