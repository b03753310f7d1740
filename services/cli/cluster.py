"""`ifr cluster up/down/status`: a local Ray cluster of N nodes on loopback (services/stack/ray_cluster.py),
to try the distributed paths on one machine. The services use a cluster when ``IFR_RAY_ADDRESS`` is
set in their environment (`ifr cluster up` prints the line to export before `ifr up`)."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import typer

from services.cli.context import stack_root
from services.common.ray_runtime import ADDRESS_ENV, RayUnavailable, loopback_environment, nodes, ray_address
from services.stack.processes import alive, spawn, stop
from services.stack.ray_cluster import read_state

app = typer.Typer(help="A local Ray cluster on loopback (IFR_RAY_ADDRESS makes the services use one).")
_MODULE = "services.stack.ray_cluster"


def state_dir() -> Path:
    return stack_root() / "ray"


def running_state() -> dict | None:
    """The local cluster's state if its keeper process is alive."""
    state = read_state(state_dir())
    return state if state is not None and alive(int(state["pid"])) else None


@app.command("up")
def up(
    nodes_: int = typer.Option(2, "--nodes", min=1, help="nodes (a head and N - 1 workers), each a raylet"),
    cpus_per_node: float = typer.Option(1.0, min=0.5, help="CPUs each node offers to Ray"),
    object_store_mb: int = typer.Option(512, min=100, help="object store per node"),
    timeout: float = typer.Option(180.0, help="seconds to wait for every node"),
) -> None:
    """Start a local cluster of N nodes (returns once every node is up) and print its address."""
    if (state := running_state()) is not None:
        typer.echo(f"a local cluster is already up ({state['nodes']} nodes): export {ADDRESS_ENV}={state['address']}")
        return
    directory = state_dir()
    argv = [sys.executable, "-m", _MODULE, "--nodes", str(nodes_), "--cpus-per-node", str(cpus_per_node)]
    argv += ["--object-store-mb", str(object_store_mb), "--state-dir", str(directory)]
    env = {**os.environ, **loopback_environment()}
    pid = spawn(argv, env=env, log_path=directory / "cluster.log", pid_path=None)
    deadline = time.monotonic() + timeout
    while (state := read_state(directory)) is None or int(state["pid"]) != pid:
        if not alive(pid):
            typer.echo(f"the cluster did not start: see {directory / 'cluster.log'}", err=True)
            raise typer.Exit(1)
        if time.monotonic() > deadline:
            stop(pid, expect=_MODULE)
            typer.echo(f"the cluster was not up after {timeout:.0f} s: see {directory / 'cluster.log'}", err=True)
            raise typer.Exit(1)
        time.sleep(0.2)
    typer.echo(f"{state['nodes']} nodes up in {state['started_in_s']} s on loopback")
    typer.echo(f"export {ADDRESS_ENV}={state['address']}")


@app.command("down")
def down() -> None:
    """Stop the local cluster and every node of it."""
    state = read_state(state_dir())
    if state is None or not alive(int(state["pid"])):
        typer.echo("no local cluster is running")
        return
    stop(int(state["pid"]), expect=_MODULE, timeout=60.0)
    typer.echo(f"stopped the local cluster at {state['address']}")


@app.command("status")
def status(as_json: bool = typer.Option(False, "--json")) -> None:
    """The nodes of the configured cluster (IFR_RAY_ADDRESS, else the local one)."""
    local = running_state()
    address = ray_address() or (local["address"] if local else None)
    if address is None:
        typer.echo(f"no cluster: {ADDRESS_ENV} is unset and no local cluster is up (ifr cluster up)")
        raise typer.Exit(1)
    try:
        found = nodes(address)
    except RayUnavailable as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(1) from None
    if as_json:
        typer.echo(json.dumps({"address": address, "nodes": found}, indent=2))
        return
    typer.echo(f"cluster {address}: {len(found)} node(s)")
    for n in found:
        typer.echo(f"  {n['node_id'][:12]}  {n['address']}  {n['cpus']:g} CPU")
