"""Ray, when a cluster is configured: ``IFR_RAY_ADDRESS`` (``auto``, ``host:port`` of a head's GCS, or
``ray://host:port``). Without it nothing here starts or imports Ray, and every path runs in-process
as on one machine.

Ray is an optional dependency (``pip install 'ifr-explore[ray]'``); a cluster address without it is a
clear error, not an ImportError deep inside a job.
"""

from __future__ import annotations

import logging
import os
import socket
import sys
from typing import Any
from urllib.parse import urlsplit

ADDRESS_ENV = "IFR_RAY_ADDRESS"
NAMESPACE = "ifr"
# Ray replaces a loopback node address with the host's outward one unless told the cluster is local
# (its "Windows or OSX" switch, which on Linux only means: keep 127.0.0.1). A local cluster listens
# on loopback only, and every process that joins it must resolve addresses the same way.
_LOOPBACK_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


class RayUnavailable(RuntimeError):
    """A cluster is configured but Ray cannot be used (not installed, or the cluster is unreachable)."""


def ray_address() -> str | None:
    """The configured cluster address, or None: the single-machine default."""
    value = os.environ.get(ADDRESS_ENV, "").strip()
    return value or None


def is_loopback(address: str) -> bool:
    host = urlsplit(address if "://" in address else f"gcs://{address}").hostname or ""
    return host in ("127.0.0.1", "localhost", "::1")


def loopback_environment() -> dict[str, str]:
    """What a process joining a loopback-only cluster needs in its environment."""
    return {_LOOPBACK_SWITCH: "0", "RAY_USAGE_STATS_ENABLED": "0"}


def connect(address: str | None = None) -> Any:
    """ray, initialised against ``address`` (default: IFR_RAY_ADDRESS); once per process."""
    address = address or ray_address()
    if address is None:
        raise RayUnavailable(f"no Ray cluster configured: set {ADDRESS_ENV} (or start one: ifr cluster up)")
    if address != "auto":
        _check_reachable(address)
        if is_loopback(address):
            os.environ.update(loopback_environment())  # read when ray is first imported
            if "ray" in sys.modules:  # imported before: tell its constants too
                sys.modules["ray"]._private.ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        import ray
    except ImportError as exc:
        raise RayUnavailable(f"{ADDRESS_ENV} is set but Ray is not installed: pip install 'ray[train]'") from exc
    if ray.is_initialized():
        return ray
    try:
        ray.init(address=address, namespace=NAMESPACE, log_to_driver=False, logging_level=logging.WARNING)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise RayUnavailable(f"cannot reach the Ray cluster at {address}: {exc}") from exc
    return ray


def _check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """A TCP connect to the head first: ray.init retries an unreachable address without end."""
    parts = urlsplit(address if "://" in address else f"gcs://{address}")
    if parts.hostname is None or parts.port is None:
        raise RayUnavailable(f"{ADDRESS_ENV}={address!r} is not auto, host:port or ray://host:port")
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=timeout_s).close()
    except OSError as exc:
        raise RayUnavailable(f"cannot reach the Ray cluster at {address}: {exc}") from exc


def nodes(address: str | None = None) -> list[dict[str, Any]]:
    """The cluster's live nodes: id, address, CPUs."""
    ray = connect(address)
    return [
        {"node_id": n["NodeID"], "address": n["NodeManagerAddress"], "cpus": n["Resources"].get("CPU", 0.0)}
        for n in ray.nodes()
        if n["Alive"]
    ]
