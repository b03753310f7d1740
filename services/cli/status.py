"""`ifr status`: which services are up and ready, which model versions they serve, and the Ray cluster's
nodes when the services use one (``IFR_RAY_ADDRESS``, or a local cluster of `ifr cluster up`; without
either, Ray is not imported)."""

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


@dataclass
class ClusterState:
    address: str
    configured: bool  # IFR_RAY_ADDRESS names it (the services use it), not only a local cluster found up
    nodes: list[dict[str, Any]] = field(default_factory=list)
    reason: str | None = None


def probe_cluster() -> ClusterState | None:
    from services.cli.cluster import running_state
    from services.common.ray_runtime import RayUnavailable, nodes, ray_address

    configured = ray_address()
    local = running_state()
    address = configured or (local["address"] if local else None)
    if address is None:
        return None
    try:
        return ClusterState(address, configured is not None, nodes(address))
    except RayUnavailable as exc:
        return ClusterState(address, configured is not None, reason=str(exc))


def status(as_json: bool = typer.Option(False, "--json", help="one JSON object instead of a table")) -> None:
    """Exit 0 when every service is ready, 1 otherwise (with the reason per service)."""
    states = [probe(name, url) for name, url in service_urls().items()]
    cluster = probe_cluster()
    # a cluster the services are told to use and that does not answer is a fault; a local one merely found is not
    cluster_ok = cluster is None or not cluster.configured or cluster.reason is None
    if as_json:
        typer.echo(
            json.dumps({**{s.name: asdict(s) for s in states}, "cluster": cluster and asdict(cluster)}, indent=2)
        )
    else:
        for s in states:
            mark = "ready" if s.ready else ("up, NOT ready" if s.alive else "DOWN")
            line = f"{s.name:<13}{s.url:<26}{mark}"
            if s.reason:
                line += f": {s.reason}"
            if s.info:
                line += "  " + " ".join(f"{k}={v}" for k, v in s.info.items())
            typer.echo(line)
        if cluster is not None:
            used = "used by the services" if cluster.configured else "local, not used (IFR_RAY_ADDRESS unset)"
            if cluster.reason is not None:
                typer.echo(f"{'cluster':<13}{cluster.address:<26}DOWN ({used}): {cluster.reason}")
            else:
                typer.echo(f"{'cluster':<13}{cluster.address:<26}{len(cluster.nodes)} node(s), {used}")
                for n in cluster.nodes:
                    typer.echo(f"  node {n['node_id'][:12]}  {n['address']}  {n['cpus']:g} CPU")
        if not all(s.alive for s in states):
            typer.echo("some services are not running: start them with `make up` (or `docker compose up`)", err=True)
    raise typer.Exit(0 if all(s.ready for s in states) and cluster_ok else 1)
