"""The KubeRay RayCluster manifest: no Kubernetes here to apply it to, so its structure is checked
against what KubeRay's ray.io/v1 RayCluster needs and against this project's own pins."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
MANIFEST = ROOT / "deploy" / "kuberay" / "raycluster.yaml"


def _containers(spec: dict) -> list[dict]:
    return spec["template"]["spec"]["containers"]


def test_the_raycluster_runs_the_pinned_ray_on_the_projects_image() -> None:
    doc = yaml.safe_load(MANIFEST.read_text())
    assert (doc["apiVersion"], doc["kind"]) == ("ray.io/v1", "RayCluster")
    pinned = re.search(r'"ray\[train\]==([0-9.]+)"', (ROOT / "pyproject.toml").read_text())
    assert pinned and doc["spec"]["rayVersion"] == pinned.group(1)
    head, workers = doc["spec"]["headGroupSpec"], doc["spec"]["workerGroupSpecs"]
    assert head["rayStartParams"]["num-cpus"] == "0"  # the head schedules; work runs on the workers
    assert workers and all(w["minReplicas"] <= w["replicas"] <= w["maxReplicas"] for w in workers)
    containers = _containers(head) + [c for w in workers for c in _containers(w)]
    dockerfile = (ROOT / "services" / "stack" / "base.Dockerfile").read_text()
    assert 'pip install -e ".${EXTRAS}"' in dockerfile  # the image with Ray is the base image with its extra
    for c in containers:
        assert c["image"] == "ifr-explore-base-ray:0.1.0", c["name"]
        assert c["resources"]["requests"] == c["resources"]["limits"], c["name"]  # a fixed share of cores
        assert {"name": "OMP_WAIT_POLICY", "value": "PASSIVE"} in c["env"], c["name"]
    for w in workers:
        env = {e["name"]: e["value"] for c in _containers(w) for e in c["env"]}
        assert env["IFR_ENV_URL"] and env["IFR_MODEL_URL"]  # rollout actors call env and model over HTTP
        assert w["rayStartParams"]["num-cpus"] == _containers(w)[0]["resources"]["requests"]["cpu"]
