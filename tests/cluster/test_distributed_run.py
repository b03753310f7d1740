"""A run on the cluster: EXPLORE on two rollout actors, the training job on two Ray Train workers."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
import redis
from typer.testing import CliRunner

from services.cli.main import app as cli
from services.common.clients.orchestrator import OrchestratorClient
from services.common.errors import ApiError
from services.common.ray_runtime import ADDRESS_ENV, loopback_environment, nodes
from services.common.replay import ReplayRecord, stream_key
from services.common.schemas.runs import RunRequest

TINY_SERVED = {"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": '{"n_points": 2048}'}


@pytest.fixture
def cluster_stack(start_service, tmp_path: Path, ray_cluster: str):  # noqa: ANN201
    on_cluster = {ADDRESS_ENV: ray_cluster, **loopback_environment()}
    env = start_service("env")
    model = start_service("model", extra_env={**TINY_SERVED, "IFR_MODEL_JOB_THREADS": "1", **on_cluster})
    orch = start_service(
        "orchestrator",
        extra_env={"IFR_ORCH_POLICY_STORE": str(tmp_path / "policies"), "IFR_ORCH_RUN_POLL_S": "0.2", **on_cluster},
    )
    return env, model, orch


def replay_records(redis_url: str, stream: str) -> list[ReplayRecord]:
    client = redis.Redis.from_url(redis_url)
    entries = client.xrange(stream_key(stream))
    client.close()
    return [ReplayRecord.model_validate_json(fields[b"record"]) for _, fields in entries]


def kill_a_rollout_actor() -> bool:
    """SIGKILL one rollout actor's process (Ray titles it ray::RolloutActor...)."""
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and b"ray::RolloutActor" in (proc / "cmdline").read_bytes():
                os.kill(int(proc.name), signal.SIGKILL)
                return True
        except OSError:
            continue
    return False


def test_a_run_explores_on_two_actors_and_trains_on_two_workers(cluster_stack, tokens, redis_url, ray_cluster):
    """...and an actor killed mid-EXPLORE is replaced, its scene played again, replay still exact."""
    spec = dict(
        room_types=["bathroom"], loops=1, interactions_per_loop=120, max_train_scenes=12, validation_scenes=2,
        epochs=2, seed=0, rollout_workers=2, train_workers=2,
    )  # fmt: skip
    with OrchestratorClient(cluster_stack[2].url, tokens["evaluator"]) as client:
        client.start_run(RunRequest(run_id="wide", **spec))
        deadline = time.monotonic() + 300
        while not (
            (s := client.run("wide")).phase == "EXPLORE" and s.interactions_spent > 0 and kill_a_rollout_actor()
        ):
            assert time.monotonic() < deadline and s.phase in {"BASELINE", "EXPLORE"}, s
            time.sleep(0.1)
        deadline = time.monotonic() + 600
        while (status := client.run("wide")).status not in {"SUCCEEDED", "FAILED", "STOPPED"}:
            assert time.monotonic() < deadline, status
            time.sleep(1.0)
        assert status.status == "SUCCEEDED", (status.message, client.run_logs("wide").logs[-3000:])
        logs = client.run_logs("wide").logs
    loop = status.loops[0]
    assert loop.rollout_workers == 2
    cluster_nodes = {n["node_id"] for n in nodes(ray_cluster)}
    assert set(loop.rollout_nodes) == cluster_nodes and len(cluster_nodes) == 2  # both nodes played scenes
    records = replay_records(redis_url, status.replay_stream)
    assert len(records) == status.interactions_total == loop.interactions == 120  # exactly the budget, once each
    assert len({r.record_id for r in records}) == len(records)
    assert "2 rollout workers on 2 node(s); 1 lost actor(s) replaced" in logs

    # `ifr status` shows the services ready and the cluster's nodes, the ones that ran the work
    urls = {
        "IFR_ENV_URL": cluster_stack[0].url,
        "IFR_MODEL_URL": cluster_stack[1].url,
        "IFR_ORCH_URL": cluster_stack[2].url,
    }
    shown = CliRunner().invoke(cli, ["status", "--json"], env={ADDRESS_ENV: ray_cluster, **urls})
    cluster = json.loads(shown.output)["cluster"]
    assert cluster["configured"] and cluster["address"] == ray_cluster and cluster["reason"] is None
    assert {n["node_id"] for n in cluster["nodes"]} == set(loop.rollout_nodes)
    table = CliRunner().invoke(cli, ["status"], env={ADDRESS_ENV: ray_cluster, **urls}).output
    assert "2 node(s), used by the services" in table and all(n[:12] in table for n in cluster_nodes)


def test_workers_without_a_cluster_are_refused_at_submission(start_service, tmp_path, tokens, monkeypatch):
    monkeypatch.delenv(ADDRESS_ENV, raising=False)
    start_service("env")
    start_service("model", extra_env=TINY_SERVED)
    orch = start_service("orchestrator", extra_env={"IFR_ORCH_POLICY_STORE": str(tmp_path / "p")})
    with OrchestratorClient(orch.url, tokens["evaluator"]) as client, pytest.raises(ApiError) as refused:
        client.start_run(RunRequest(run_id="wide", room_types=["bathroom"], rollout_workers=2))
    error = refused.value
    assert error.status == 422 and error.code == "no_cluster" and "rollout_workers" in str(error)
