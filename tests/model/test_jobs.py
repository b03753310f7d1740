"""Training jobs through Redis: replay the real env service wrote, a real worker process, the
record's life. Scenes are the benchmark's (the env service as a process, see conftest.py)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient

from services.common.redis_client import open_redis
from services.model.config import ModelSettings
from services.model.jobs.records import JobRecords
from services.model.jobs.runner import ORPHAN_MESSAGE
from services.model.main import create_app
from services.model.training import resolve_precision
from tests.model._api_data import bearer, wait_ready
from tests.model._env_data import ENV_POINTS, small_scenes

TERMINAL = {"SUCCEEDED", "FAILED", "STOPPED"}
TINY = {"preset": "tiny", "n_points": ENV_POINTS}  # narrow networks on the env's 2048-point clouds
TINY_SERVED = {"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": f'{{"n_points": {ENV_POINTS}}}'}


@pytest.fixture
def scene_ids(explorer) -> list[str]:
    """The four smallest bathroom train scenes of the benchmark."""
    return small_scenes(explorer, 4)


@pytest.fixture
def jobs_client(model_settings: ModelSettings, env) -> Iterator[TestClient]:
    """The model app in process, talking to the real env service over HTTP (so does its worker)."""
    settings = model_settings.model_copy(
        update={"env_url": env.url, "require_env": True, "init_overrides": {"n_points": ENV_POINTS}}
    )
    with TestClient(create_app(settings)) as client:
        wait_ready(client)
        yield client


def wait_status(client: TestClient, token: str, job_id: str, states: set[str], timeout: float = 90.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/v1/jobs/{job_id}", headers=bearer(token)).json()
        if job["status"] in states:
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} never reached {states}: {job}")


def test_tiny_job_end_to_end_lowers_the_loss(jobs_client, tokens, play_replay, explorer, scene_ids) -> None:
    ev, admin = tokens["evaluator"], tokens["admin"]
    # every trigger of each scene acted on (its rows hold the relations) plus eight bystanders
    replay = play_replay("bathroom-loop1", scene_ids)
    assert all(replay.positives[s] > 0 for s in scene_ids), replay
    spec = {
        "job_id": "tiny-e2e",
        "kind": "both",
        "replay_stream": "bathroom-loop1",
        "epochs": 6,
        "seed": 0,
        "net_config": TINY,
        "lr": 3e-3,
        "batch_size": 64,  # three training scenes: whole-scene steps would be three per epoch
    }
    submitted = jobs_client.post("/v1/jobs", json=spec, headers=bearer(ev))
    assert submitted.status_code == 202, submitted.text
    assert submitted.json()["status"] in {"PENDING", "RUNNING"}

    # inference stays responsive while the worker process trains
    running = wait_status(jobs_client, ev, "tiny-e2e", {"RUNNING"} | TERMINAL)
    started = time.perf_counter()
    prior = jobs_client.post("/v1/priors", json={"scene_id": scene_ids[0]}, headers=bearer(tokens["participant"]))
    assert prior.status_code == 200 and time.perf_counter() - started < 2.0, prior.text
    assert running["status"] != "FAILED", running

    job = wait_status(jobs_client, ev, "tiny-e2e", TERMINAL)
    assert job["status"] == "SUCCEEDED", jobs_client.get("/v1/jobs/tiny-e2e/logs", headers=bearer(ev)).json()
    br = [h["loss"] for h in job["history"] if h["stage"] == "br"]
    sr = [h["loss"] for h in job["history"] if h["stage"] == "sr"]
    assert len(br) == 6 and len(sr) == 6
    assert br[-1] < 0.8 * br[0], br
    assert sr[-1] < sr[0], sr
    assert job["progress"]["stage"] == "sr" and job["progress"]["epoch"] == 6
    logs = jobs_client.get("/v1/jobs/tiny-e2e/logs", headers=bearer(ev)).json()["logs"]
    assert replay.log_line in logs and "br epoch 6/6" in logs and "in this process" in logs

    version = job["result_version"]
    listed = jobs_client.get("/v1/models", headers=bearer(ev)).json()
    assert version in [m["version"] for m in listed["items"]]
    # the card names the precision BR trained in, resolved on this machine ("auto" asked)
    card = jobs_client.get(f"/v1/models/{version}", headers=bearer(ev)).json()["card"]
    assert card["br_precision"] == resolve_precision("auto") and '"precision":"auto"' in card["training_command"]
    assert jobs_client.post(f"/v1/models/{version}/promote", headers=bearer(ev)).status_code == 403
    promoted = jobs_client.post(f"/v1/models/{version}/promote", headers=bearer(admin))
    assert promoted.status_code == 200 and promoted.json()["trained"] is True
    again = jobs_client.post("/v1/priors", json={"scene_id": scene_ids[1]}, headers=bearer(tokens["participant"]))
    assert again.json()["model_version"] == version and again.json()["trained"] is True
    # the loss fell for the relations too, not only by learning to say "no": the trained R^b ranks
    # the scenes' true relations above the other pairs (a random init scores both alike)
    true_pairs, other_pairs = [], []
    for scene_id in scene_ids:
        adjacency = explorer.ground_truth(scene_id).adjacency
        prior = jobs_client.post("/v1/priors", json={"scene_id": scene_id}, headers=bearer(tokens["participant"]))
        rb = np.reshape(prior.json()["binary_prior"]["data"], adjacency.shape)
        true_pairs.append(rb[adjacency].mean())
        other_pairs.append(rb[~adjacency].mean())
    assert np.mean(true_pairs) > np.mean(other_pairs), (true_pairs, other_pairs)


def test_setup_failure_ends_failed_with_a_message(jobs_client, tokens) -> None:
    ev = tokens["evaluator"]
    spec = {"job_id": "empty", "kind": "br", "replay_stream": "nothing-here", "epochs": 1, "net_config": TINY}
    assert jobs_client.post("/v1/jobs", json=spec, headers=bearer(ev)).status_code == 202
    job = wait_status(jobs_client, ev, "empty", TERMINAL)
    assert job["status"] == "FAILED" and "'nothing-here' is empty" in job["message"]
    assert job["finished_at"] is not None and job["result_version"] is None


def test_a_bad_net_config_is_refused_at_submit_and_never_queued(jobs_client, tokens) -> None:
    ev = tokens["evaluator"]
    base = {"kind": "br", "replay_stream": "s-bad", "epochs": 1}
    cases = {
        "sized": {"preset": "tiny", "sa_mlps": [[1 << 20] * 3] * 4},  # would allocate terabytes
        "typo": {"preset": "tiny", "edge_inti": 1},
        "wrong type": {"preset": "tiny", "gamma": "high"},
        "preset": {"preset": "huge"},
    }
    for k, config in enumerate(cases.values()):
        answer = jobs_client.post(
            "/v1/jobs", json={**base, "job_id": f"bad-{k}", "net_config": config}, headers=bearer(ev)
        )
        assert answer.status_code == 422, (config, answer.text)
        assert answer.json()["error"]["code"] == "validation_error" and "net_config" in answer.text
    assert jobs_client.get("/v1/jobs", headers=bearer(ev)).json()["items"] == []


def test_train_workers_without_a_cluster_are_refused_at_submit(jobs_client, tokens, monkeypatch) -> None:
    """More than one Ray Train worker needs the service on a cluster: a 422 naming the field, not a
    job that fails later."""
    monkeypatch.delenv("IFR_RAY_ADDRESS", raising=False)
    body = {"job_id": "wide", "kind": "br", "replay_stream": "s-wide", "net_config": {"preset": "tiny"}}
    answer = jobs_client.post("/v1/jobs", json={**body, "train_workers": 2}, headers=bearer(tokens["evaluator"]))
    assert answer.status_code == 422, answer.text
    error = answer.json()["error"]
    assert error["code"] == "no_cluster" and "IFR_RAY_ADDRESS" in error["message"]
    assert jobs_client.get("/v1/jobs", headers=bearer(tokens["evaluator"])).json()["items"] == []


def test_client_chosen_id_is_idempotent(jobs_client, tokens) -> None:
    ev = tokens["evaluator"]
    spec = {"job_id": "same", "kind": "br", "replay_stream": "s1", "epochs": 1, "net_config": TINY}
    first = jobs_client.post("/v1/jobs", json=spec, headers=bearer(ev)).json()
    second = jobs_client.post("/v1/jobs", json=spec, headers=bearer(ev))
    assert second.status_code == 202 and second.json()["created_at"] == first["created_at"]
    clash = jobs_client.post("/v1/jobs", json={**spec, "epochs": 2}, headers=bearer(ev))
    assert clash.status_code == 409 and clash.json()["error"]["code"] == "job_id_taken"
    listed = jobs_client.get("/v1/jobs", headers=bearer(ev)).json()
    assert [j["job_id"] for j in listed["items"]] == ["same"]
    assert jobs_client.post("/v1/jobs", json=spec, headers=bearer(tokens["participant"])).status_code == 403


# "²" passes str.isdigit() but not int(); "1" * 40 overflows Redis's integers; "999" is past the end
@pytest.mark.parametrize("token", ["x1", "²", "1" * 40, "999"])
def test_a_page_token_this_service_never_gave_is_a_422(jobs_client, tokens, token) -> None:
    answer = jobs_client.get("/v1/jobs", params={"page_token": token}, headers=bearer(tokens["evaluator"]))
    assert answer.status_code == 422 and answer.json()["error"]["code"] == "validation_error"


def test_stop_works_from_every_state(jobs_client, tokens, play_replay, scene_ids) -> None:
    ev = tokens["evaluator"]
    play_replay("long", scene_ids[:2])
    long_spec = {"kind": "br", "replay_stream": "long", "epochs": 1000, "net_config": TINY}
    jobs_client.post("/v1/jobs", json={**long_spec, "job_id": "a"}, headers=bearer(ev))
    wait_status(jobs_client, ev, "a", {"RUNNING"})
    jobs_client.post("/v1/jobs", json={**long_spec, "job_id": "b"}, headers=bearer(ev))
    # b waits behind a (one worker at a time): stopping it ends it at once
    stopped = jobs_client.post("/v1/jobs/b/stop", headers=bearer(ev)).json()
    assert stopped["status"] == "STOPPED" and stopped["started_at"] is None
    # a is training: it stops after its current batch, without writing a version
    wait_status(jobs_client, ev, "a", {"RUNNING"})
    assert jobs_client.post("/v1/jobs/a/stop", headers=bearer(ev)).json()["stop_requested"] is True
    a = wait_status(jobs_client, ev, "a", TERMINAL, timeout=30)
    assert a["status"] == "STOPPED" and a["result_version"] is None
    # a finished job stays as it ended
    assert jobs_client.post("/v1/jobs/a/stop", headers=bearer(ev)).json()["status"] == "STOPPED"
    assert jobs_client.post("/v1/jobs/nope/stop", headers=bearer(ev)).status_code == 404


def test_running_job_orphaned_by_a_crash_is_failed_at_startup(model_settings, redis_url, tokens) -> None:
    from services.common.schemas.models import JobRequest

    async def orphan() -> None:
        redis = open_redis(redis_url)
        records = JobRecords(redis)
        request = JobRequest(job_id="orphan", kind="br", replay_stream="x", net_config=TINY)
        await records.create("orphan", "judge", request, None)
        await records.transition("orphan", ["PENDING"], "RUNNING", started_at=repr(time.time()))
        await redis.aclose()

    asyncio.run(orphan())
    with TestClient(create_app(model_settings)) as client:
        job = wait_status(client, tokens["evaluator"], "orphan", TERMINAL, timeout=10)
    assert job["status"] == "FAILED" and job["message"] == ORPHAN_MESSAGE


def test_service_restart_mid_job_never_leaves_it_running(start_service, tokens, play_replay, scene_ids) -> None:
    replay = play_replay("restart", scene_ids[:2])
    # started after the env service (the ``env`` fixture), so IFR_ENV_URL names it
    model = start_service("model", extra_env={**TINY_SERVED, "IFR_MODEL_JOB_THREADS": "1"})
    from services.common.clients.model import ModelClient
    from services.common.schemas.models import JobRequest

    client = ModelClient(model.url, tokens["evaluator"])
    client.submit_job(JobRequest(job_id="mid", kind="br", replay_stream="restart", epochs=1000, net_config=TINY))
    deadline = time.monotonic() + 60
    while client.job("mid").status != "RUNNING" and time.monotonic() < deadline:
        time.sleep(0.1)
    assert client.job("mid").status == "RUNNING"
    model.restart()
    job = client.job("mid")
    assert job.status == "FAILED" and "submit it again" in (job.message or "")
    # and the restarted service still serves, a scene of the env service by id
    participant = ModelClient(model.url, tokens["participant"])
    assert participant.prior(scene_id=scene_ids[0]).num_objects == replay.num_objects[scene_ids[0]]


def test_a_crashed_service_leaves_no_job_running(start_service, tokens, play_replay, scene_ids) -> None:
    """SIGKILL: no shutdown code runs. The worker dies with its service (PDEATHSIG) and the next
    service fails the job once the dead runner's heartbeat has expired."""
    import os
    import signal

    from services.common.clients.model import ModelClient
    from services.common.schemas.models import JobRequest

    play_replay("crash", scene_ids[:2])
    extra = {**TINY_SERVED, "IFR_MODEL_JOB_THREADS": "1", "IFR_MODEL_JOB_HEARTBEAT_TTL_S": "1.5"}
    model = start_service("model", extra_env=extra)
    client = ModelClient(model.url, tokens["evaluator"])
    client.submit_job(JobRequest(job_id="crash", kind="br", replay_stream="crash", epochs=1000, net_config=TINY))
    deadline = time.monotonic() + 60
    while client.job("crash").status != "RUNNING" and time.monotonic() < deadline:
        time.sleep(0.1)
    os.kill(model.pid, signal.SIGKILL)
    model.stop()
    model.start()
    deadline = time.monotonic() + 15
    while client.job("crash").status == "RUNNING" and time.monotonic() < deadline:
        time.sleep(0.2)
    job = client.job("crash")
    assert job.status == "FAILED" and job.message == ORPHAN_MESSAGE


def wait_log(client: TestClient, token: str, job_id: str, text: str, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        logs = client.get(f"/v1/jobs/{job_id}/logs", headers=bearer(token)).json()["logs"]
        if text in logs:
            return logs
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} never logged {text!r}")


def test_job_on_replay_the_real_env_service_wrote(jobs_client, tokens, play_replay, scene_ids, redis_url) -> None:
    """The whole loop with the real env service: its episodes append the replay stream, the job's
    worker reads it through the consumer group and fetches the scenes' 2048-point clouds back from
    it; it acknowledges what it trained on, and a record appended during the job is left new."""
    import redis as redis_sync

    from services.common.replay import stream_key
    from services.model.jobs.replay_source import GROUP

    replay = play_replay("real-loop", scene_ids[:2])
    ev = tokens["evaluator"]
    spec = {"job_id": "real", "kind": "both", "replay_stream": "real-loop", "epochs": 2, "net_config": TINY}
    assert jobs_client.post("/v1/jobs", json=spec, headers=bearer(ev)).status_code == 202
    wait_log(jobs_client, ev, "real", "replay up to ")
    direct = redis_sync.Redis.from_url(redis_url)
    key = stream_key("real-loop")
    ((_, fields),) = direct.xrange(key, count=1)
    late = direct.xadd(key, fields).decode()  # during the job: not the job's to acknowledge
    job = wait_status(jobs_client, ev, "real", TERMINAL)
    assert job["status"] == "SUCCEEDED", jobs_client.get("/v1/jobs/real/logs", headers=bearer(ev)).json()
    assert job["version"] == job["result_version"] and job["replay_upto"] < late
    assert job["replay_records"] == job["replay_acknowledged"] == replay.records
    (group,) = direct.xinfo_groups(key)
    assert group["name"].decode() == GROUP and group["pending"] == 0
    assert group["last-delivered-id"].decode() == job["replay_upto"] and group["lag"] == 1
    direct.close()
    assert replay.log_line in jobs_client.get("/v1/jobs/real/logs", headers=bearer(ev)).json()["logs"]
    # a robot session on an env scene, by id, with the trained version
    session = jobs_client.post(
        "/v1/sessions",
        json={"scene_id": scene_ids[0], "model_version": job["result_version"]},
        headers=bearer(tokens["participant"]),
    )
    assert session.status_code == 201, session.text
    assert session.json()["model_version"] == job["result_version"] and session.json()["trained"] is True
    assert session.json()["num_objects"] == replay.num_objects[scene_ids[0]]
