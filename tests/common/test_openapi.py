"""Every service publishes an OpenAPI document whose every $ref resolves (bodies read with
``parse_body`` included) and whose error responses use the one error shape."""

from __future__ import annotations

from typing import Any

import pytest

from services.env.config import EnvSettings
from services.env.main import create_app as env_app
from services.evaluator.config import EvaluatorSettings
from services.evaluator.main import create_app as evaluator_app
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


def _spec(name: str, tmp_path, auth_secret: str) -> dict[str, Any]:
    common = {"redis_url": "redis://:x@127.0.0.1:9/0", "auth_secret": auth_secret}
    app = {
        "env": lambda: env_app(EnvSettings(**common, data_dir=tmp_path)),
        "model": lambda: model_app(ModelSettings(**common, store=tmp_path / "m")),
        "orchestrator": lambda: orchestrator_app(OrchestratorSettings(**common)),
        "evaluator": lambda: evaluator_app(EvaluatorSettings(**common)),
    }[name]()
    return app.openapi()


@pytest.mark.parametrize("name", ["env", "model", "orchestrator", "evaluator"])
def test_openapi_refs_resolve(name: str, tmp_path, auth_secret: str) -> None:
    spec = _spec(name, tmp_path, auth_secret)
    schemas = spec["components"]["schemas"]
    missing = {r for r in _refs(spec) if r.removeprefix("#/components/schemas/") not in schemas}
    assert not missing, f"{name}: unresolved $refs {sorted(missing)}"
    assert "ErrorResponse" in schemas and "/readyz" in spec["paths"]


@pytest.mark.parametrize("name", ["env", "model"])
def test_openapi_documents_the_frame_the_binary_form_and_the_status_codes(name: str, tmp_path, auth_secret) -> None:
    spec = _spec(name, tmp_path, auth_secret)
    description = spec["info"]["description"]
    assert "z up" in description and "metres" in description and "origin" in description
    assert "ifr.json" in description and '{"$array"' in description
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            declared = [code for code in operation["responses"] if code.startswith("2")]
            assert len(declared) == 1, f"{method} {path} documents {declared}"


def test_sessions_document_201_and_the_tensors_of_a_binary_request(tmp_path, auth_secret) -> None:
    spec = _spec("model", tmp_path, auth_secret)
    create = spec["paths"]["/v1/sessions"]["post"]
    assert "200" not in create["responses"]
    assert set(create["responses"]["201"]["content"]) == {"application/json", "application/x-safetensors"}
    binary = create["requestBody"]["content"]["application/x-safetensors"]
    assert binary["x-ifr-tensors"] == ["scene.points", "scene.centres", "scene.scales"]
    assert "safetensors" in binary["schema"]["description"]
