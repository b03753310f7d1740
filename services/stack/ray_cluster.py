"""A local Ray cluster of N nodes on loopback, for trying the distributed paths and for the tests.

``python -m services.stack.ray_cluster --nodes N --state-dir DIR`` starts a head and N - 1 worker
nodes (Ray's own multi-node-on-one-machine support, ``ray.cluster_utils.Cluster``), each with its own
raylet and object store, all listening on 127.0.0.1; writes ``DIR/cluster.json`` (address, pid,
nodes) once every node is up, and holds the cluster until SIGTERM, when it shuts every node down
(Ray's reaper also takes the nodes with it if this process dies). ``ifr cluster up/down`` drive it.
A real multi-machine cluster is ``ray start`` on each machine (or KubeRay); only the address changes.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

from services.common.ray_runtime import loopback_environment

STATE_FILE = "cluster.json"


def state_path(state_dir: Path) -> Path:
    return state_dir / STATE_FILE


def read_state(state_dir: Path) -> dict | None:
    try:
        return json.loads(state_path(state_dir).read_text())
    except (OSError, ValueError):
        return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=2)
    parser.add_argument("--cpus-per-node", type=float, default=1.0)
    parser.add_argument("--object-store-mb", type=int, default=512, help="per node")
    parser.add_argument("--state-dir", type=Path, required=True)
    args = parser.parse_args()
    if args.nodes < 1:
        parser.error("--nodes must be >= 1")
    os.environ.update(loopback_environment())
    from ray.cluster_utils import Cluster

    node_args = {
        "node_ip_address": "127.0.0.1",
        "num_cpus": args.cpus_per_node,
        "object_store_memory": args.object_store_mb * 1024 * 1024,
    }
    started = time.monotonic()
    cluster = Cluster(initialize_head=True, head_node_args={**node_args, "include_dashboard": False})
    for _ in range(args.nodes - 1):
        cluster.add_node(**node_args)
    args.state_dir.mkdir(parents=True, exist_ok=True)
    state = {
        "address": cluster.address,
        "pid": os.getpid(),
        "nodes": args.nodes,
        "cpus_per_node": args.cpus_per_node,
        "started_in_s": round(time.monotonic() - started, 1),
    }
    tmp = state_path(args.state_dir).with_suffix(".tmp")
    tmp.write_text(json.dumps(state))
    tmp.replace(state_path(args.state_dir))
    print(json.dumps(state), flush=True)

    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    done.wait()
    try:
        cluster.shutdown()
    finally:
        state_path(args.state_dir).unlink(missing_ok=True)
    sys.exit(0)


if __name__ == "__main__":
    main()
