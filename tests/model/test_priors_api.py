"""Scene priors and posteriors over HTTP: both encodings, the feature cache, env scenes by id."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient

from services.common.codec import BINARY_MEDIA_TYPE, array_to_wire, pack, unpack
from services.model.main import create_app
from tests.model._api_data import bearer, make_scene, wait_ready
from tests.model._env_data import ENV_POINTS, scene_fetches, small_scenes

BINARY = {"content-type": BINARY_MEDIA_TYPE, "accept": BINARY_MEDIA_TYPE}


def as_json(scene: dict[str, np.ndarray]) -> dict:
    return {k: array_to_wire(v) for k, v in scene.items()}


def count_encodes(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Calls of the served predictor's encoder, as a list of object counts."""
    predictor = client.app.state.serving.current.predictor
    calls: list[int] = []
    original = predictor.encode

    def spy(points: np.ndarray) -> np.ndarray:
        calls.append(points.shape[0])
        return original(points)

    monkeypatch.setattr(predictor, "encode", spy)
    return calls


def test_prior_json_and_binary_agree(client, tokens) -> None:
    scene = make_scene(6)
    h = bearer(tokens["participant"])
    by_json = client.post("/v1/priors", json={"scene": as_json(scene)}, headers=h)
    assert by_json.status_code == 200, by_json.text
    body = by_json.json()
    assert body["binary_prior"]["datatype"] == "FP32" and body["binary_prior"]["shape"] == [6, 6]
    assert body["scene_prior"]["shape"] == [6, 6] and body["trained"] is False
    by_binary = client.post("/v1/priors", content=pack({"scene": scene}), headers={**h, **BINARY})
    assert by_binary.headers["content-type"] == BINARY_MEDIA_TYPE
    doc = unpack(by_binary.content)
    assert doc["model_version"] == body["model_version"] and doc["scene_prior"].dtype == np.float32
    np.testing.assert_allclose(doc["scene_prior"], np.reshape(body["scene_prior"]["data"], (6, 6)), atol=1e-6)
    assert ((doc["binary_prior"] > 0) & (doc["binary_prior"] < 1)).all()


def test_prior_needs_a_token(client) -> None:
    answer = client.post("/v1/priors", json={"scene": as_json(make_scene(2))})
    assert answer.status_code == 401 and answer.json()["error"]["code"] == "missing_token"


def test_repeated_scene_is_not_re_encoded(client, tokens, monkeypatch) -> None:
    calls = count_encodes(client, monkeypatch)
    scene, h = make_scene(5, seed=3), {**bearer(tokens["participant"]), **BINARY}
    first = unpack(client.post("/v1/priors", content=pack({"scene": scene}), headers=h).content)
    # same clouds, new placement: the encodings are reused, the scene prior follows the placement
    moved = {**scene, "centres": scene["centres"] + 1.0}
    second = unpack(client.post("/v1/priors", content=pack({"scene": moved}), headers=h).content)
    assert calls == [5]
    assert first["reused_features"] is False and second["reused_features"] is True
    np.testing.assert_array_equal(first["binary_prior"], second["binary_prior"])
    post = client.post("/v1/posteriors", content=pack({"scene": scene}), headers=h)
    assert post.status_code == 200 and calls == [5]


def test_posterior_writes_observed_rows_and_thresholds_at_tau(client, tokens) -> None:
    scene, h = make_scene(5, seed=1), {**bearer(tokens["participant"]), **BINARY}
    body = {"scene": scene, "observed": [{"object_id": 2, "changed": [0, 4]}], "tau": 0.5}
    doc = unpack(client.post("/v1/posteriors", content=pack(body), headers=h).content)
    assert doc["posterior"].shape == (5, 5) and doc["tau"] == 0.5
    np.testing.assert_array_equal(doc["posterior"][2], [1, 0, 0, 0, 1])
    np.testing.assert_array_equal(doc["graph"], doc["posterior"] > 0.5)
    assert doc["graph"].dtype == np.bool_


def test_pinned_unknown_version_is_404(client, tokens) -> None:
    body = {"scene": as_json(make_scene(2)), "model_version": "no-such-version"}
    answer = client.post("/v1/priors", json=body, headers=bearer(tokens["participant"]))
    assert answer.status_code == 404 and answer.json()["error"]["details"][0]["field"] == "model_version"


@pytest.fixture
def env_client(model_settings, env) -> Iterator[TestClient]:
    """The model app in process, fetching scenes by id from the real env service."""
    settings = model_settings.model_copy(
        update={"env_url": env.url, "require_env": True, "init_overrides": {"n_points": ENV_POINTS}}
    )
    with TestClient(create_app(settings)) as client:
        wait_ready(client)
        yield client


def test_prior_of_an_env_scene_is_fetched_once_and_cached(env_client, env, explorer, tokens) -> None:
    (scene_id,) = small_scenes(explorer, 1)
    size = explorer.get_scene(scene_id).num_objects
    fetched = scene_fetches(env.url)
    h = bearer(tokens["participant"])
    first = env_client.post("/v1/priors", json={"scene_id": scene_id}, headers=h).json()
    second = env_client.post("/v1/priors", json={"scene_id": scene_id}, headers=h).json()
    assert first["num_objects"] == size and first["scene_prior"] == second["scene_prior"]
    assert first["scene_prior"]["shape"] == [size, size]
    assert (first["reused_features"], second["reused_features"]) == (False, True)
    assert scene_fetches(env.url) - fetched == 1  # counted by the env service itself
    missing = env_client.post("/v1/priors", json={"scene_id": "bathroom-train-9999"}, headers=h)
    assert missing.status_code == 404 and missing.json()["error"]["details"][0]["field"] == "scene_id"


def test_readiness_reports_the_env_service(model_settings, env) -> None:
    settings = model_settings.model_copy(update={"env_url": env.url, "require_env": True})
    with TestClient(create_app(settings)) as client:
        wait_ready(client)
        assert client.get("/readyz").json()["checks"]["env"] == "ok"
        env.stop()
        answer = client.get("/readyz")
        assert answer.status_code == 503 and "env" in {d["field"] for d in answer.json()["error"]["details"]}


def test_refusing_random_init_says_how_to_train(model_settings, tokens) -> None:
    settings = model_settings.model_copy(update={"serve_random_init": False})
    with TestClient(create_app(settings)) as client:
        import time

        deadline = time.monotonic() + 30  # until the lifespan's load has run and refused the random init
        while "POST /v1/jobs" not in (ready := client.get("/readyz")).text and time.monotonic() < deadline:
            time.sleep(0.02)
        assert ready.status_code == 503 and "POST /v1/jobs" in ready.json()["error"]["message"]
        answer = client.post(
            "/v1/priors", json={"scene": as_json(make_scene(2))}, headers=bearer(tokens["participant"])
        )
        assert answer.status_code == 503 and answer.json()["error"]["code"] == "model_not_loaded"


def test_openapi_documents_both_encodings(client) -> None:
    spec = client.get("/openapi.json").json()
    prior = spec["paths"]["/v1/priors"]["post"]
    assert set(prior["requestBody"]["content"]) == {"application/json", BINARY_MEDIA_TYPE}
    assert BINARY_MEDIA_TYPE in prior["responses"]["200"]["content"]
    assert "PriorRequest" in spec["components"]["schemas"] and "SessionState" in spec["components"]["schemas"]
    refs: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, dict):
            if isinstance(node.get("$ref"), str):
                refs.append(node["$ref"].rsplit("/", 1)[-1])
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(spec)
    assert refs and set(refs) <= set(spec["components"]["schemas"])
