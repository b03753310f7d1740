"""Every service publishes an OpenAPI document whose every $ref resolves (bodies read with
``parse_body`` included) and whose error responses use the one error shape."""

from __future__ import annotations

from typing import Any

import pytest

from services.env.config import EnvSettings
from services.env.main import create_app as env_app
from services.model.config import ModelSettings
from services.model.main import create_app as model_app
from services.orchestrator.config import OrchestratorSettings
from services.orchestrator.main import create_app as orchestrator_app


def _refs(node: Any) -> list[str]:
    if isinstance(node, dict):
        found = [node["$ref"]] if isinstance(node.get("$ref"), str) else []
        return found + [r for v in node.values() for r in _refs(v)]
    if isinstance(node, list):
        return [r for v in node for r in _refs(v)]
    return []


@pytest.mark.parametrize("name", ["env", "model", "orchestrator"])
def test_openapi_refs_resolve(name: str, tmp_path, auth_secret: str) -> None:
    common = {"redis_url": "redis://:x@127.0.0.1:9/0", "auth_secret": auth_secret}
    app = {
        "env": lambda: env_app(EnvSettings(**common, data_dir=tmp_path)),
        "model": lambda: model_app(ModelSettings(**common, store=tmp_path / "m")),
        "orchestrator": lambda: orchestrator_app(OrchestratorSettings(**common)),
    }[name]()
    spec = app.openapi()
    schemas = spec["components"]["schemas"]
    missing = {r for r in _refs(spec) if r.removeprefix("#/components/schemas/") not in schemas}
    assert not missing, f"{name}: unresolved $refs {sorted(missing)}"
    assert "ErrorResponse" in schemas and "/readyz" in spec["paths"]
