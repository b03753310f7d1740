"""What the services write to their logs, as processes: JSON lines, and no line per health probe
(the model's readiness probe of env used to log an httpx INFO line on every /readyz)."""

from __future__ import annotations

import json

import httpx


def test_health_probes_leave_no_log_lines_and_lines_are_json(start_service) -> None:
    env = start_service("env")
    model = start_service("model", extra_env={"IFR_MODEL_INIT_PRESET": "tiny"})
    before = len(model.log().splitlines()), len(env.log().splitlines())
    for _ in range(5):
        assert httpx.get(f"{model.url}/readyz", timeout=10).status_code == 200
        assert httpx.get(f"{env.url}/healthz", timeout=10).status_code == 200
    after = len(model.log().splitlines()), len(env.log().splitlines())
    assert after == before, model.log().splitlines()[before[0]:]
    for handle in (env, model):  # every line, uvicorn's own included
        records = [json.loads(line) for line in handle.log().splitlines()]
        assert records and all({"time", "level", "request_id", "logger", "message"} <= set(r) for r in records)
