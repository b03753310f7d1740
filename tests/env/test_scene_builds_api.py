"""The env service builds missing scenes on demand only within its limit: walking the ids of the
benchmark (as a fuzzer did, building 441 scenes) gets 429 with Retry-After, not a CPU and disk bill."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient

from services.env.config import EnvSettings
from services.env.main import create_app


def test_no_builds_on_demand_when_the_limit_is_zero(redis_url, auth_secret, auth, tmp_path: Path) -> None:
    settings = EnvSettings(redis_url=redis_url, auth_secret=auth_secret, data_dir=tmp_path, scene_builds_per_hour=0)
    with TestClient(create_app(settings)) as api:
        answer = api.get("/v1/scenes/kitchen-train-0000", headers=auth["participant"])
        assert answer.status_code == 429 and answer.json()["error"]["code"] == "too_many_requests"
        assert int(answer.headers["retry-after"]) > 0 and "ifr data generate" in answer.json()["error"]["message"]
        created = api.post("/v1/episodes", json={"scene_id": "kitchen-train-0001"}, headers=auth["participant"])
        assert created.status_code == 429
        assert api.get("/v1/scenes/kitchen-train-9999", headers=auth["participant"]).status_code == 404
    assert not list(tmp_path.rglob("*.safetensors"))


def test_built_scenes_are_served_whatever_the_limit(api, redis_url, auth_secret, auth, data_dir, scene_id) -> None:
    assert api.get(f"/v1/scenes/{scene_id}", headers=auth["participant"]).status_code == 200  # built now
    settings = EnvSettings(redis_url=redis_url, auth_secret=auth_secret, data_dir=data_dir, scene_builds_per_hour=0)
    with TestClient(create_app(settings)) as api:
        assert api.get(f"/v1/scenes/{scene_id}", headers=auth["participant"]).status_code == 200


def test_evaluators_build_what_they_ask_for(redis_url, auth_secret, auth, tmp_path: Path) -> None:
    """The orchestrator and evaluations (evaluator tokens) walk whole splits: the limit is for participants."""
    settings = EnvSettings(redis_url=redis_url, auth_secret=auth_secret, data_dir=tmp_path, scene_builds_per_hour=0)
    with TestClient(create_app(settings)) as api:
        assert api.get("/v1/scenes/bathroom-train-0000", headers=auth["participant"]).status_code == 429
        assert api.get("/v1/scenes/bathroom-train-0000", headers=auth["evaluator"]).status_code == 200
        assert api.get("/v1/scenes/bathroom-train-0000/ground-truth", headers=auth["admin"]).status_code == 200
    assert list(tmp_path.rglob("bathroom-train-0000.safetensors"))
