"""Bad input is a 422 (or 413) naming the field, and never reaches a network."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest
from fastapi.testclient import TestClient

from services.common.auth import TokenLimits, issue_token, verify_token
from services.common.codec import BINARY_MEDIA_TYPE, array_to_wire, pack
from services.common.errors import ApiError
from tests.model._api_data import bearer, make_scene


@pytest.fixture
def guarded(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> TestClient:
    """The client, with the served networks made to fail the test if anything reaches them."""
    predictor = client.app.state.serving.current.predictor

    def forbidden(*_: object, **__: object) -> None:
        raise AssertionError("bad input reached the network")

    for name in ("encode", "binary_prior", "scene_prior", "posterior"):
        monkeypatch.setattr(predictor, name, forbidden)
    return client


def post_binary(client: TestClient, path: str, body: dict, token: str):
    headers = {**bearer(token), "content-type": BINARY_MEDIA_TYPE}
    return client.post(path, content=pack(body), headers=headers)


def fields_of(answer) -> list[str]:
    return [d["field"] for d in answer.json()["error"]["details"]]


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"points": np.zeros((3, 100, 3), np.float32)}, "scene.points"),  # wrong point count
        ({"points": np.zeros((3, 128), np.float32)}, "scene.points"),  # wrong shape
        ({"points": np.zeros((3, 128, 2), np.float32)}, "scene.points"),
        ({"points": np.zeros((3, 128, 3), np.int32)}, "scene.points"),  # not floating point
        ({"centres": np.zeros((2, 3), np.float32)}, "scene.centres"),
        ({"scales": -np.ones(3, np.float32)}, "scene.scales"),
        ({"scales": np.ones((3, 1), np.float32)}, "scene.scales"),
    ],
)
def test_shapes_the_network_cannot_take(guarded, tokens, change, field) -> None:
    scene = {**make_scene(3), **change}
    for path in ("/v1/priors", "/v1/posteriors", "/v1/sessions"):
        answer = post_binary(guarded, path, {"scene": scene}, tokens["participant"])
        assert answer.status_code == 422, answer.text
        assert fields_of(answer) == [field]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_coordinates_binary(guarded, tokens, bad) -> None:
    scene = make_scene(3)
    scene["points"][1, 7, 2] = bad
    answer = post_binary(guarded, "/v1/priors", {"scene": scene}, tokens["participant"])
    assert answer.status_code == 422 and fields_of(answer) == ["scene.points"]


@pytest.mark.parametrize("literal", ["NaN", "Infinity"])
def test_non_finite_coordinates_json(guarded, tokens, literal) -> None:
    scene = {k: array_to_wire(v) for k, v in make_scene(2).items()}
    scene["centres"]["data"][4] = "__BAD__"
    text = json.dumps({"scene": scene}).replace('"__BAD__"', literal)
    headers = {**bearer(tokens["participant"]), "content-type": "application/json"}
    answer = guarded.post("/v1/priors", content=text, headers=headers)
    assert answer.status_code == 422 and fields_of(answer) == ["scene.centres"]


def test_more_objects_than_the_maximum(guarded, tokens) -> None:
    answer = post_binary(guarded, "/v1/priors", {"scene": make_scene(81)}, tokens["participant"])
    assert answer.status_code == 422 and fields_of(answer) == ["scene.points"]
    assert "maximum of 80" in answer.json()["error"]["message"]


def test_body_over_the_size_limit_is_413(guarded, tokens) -> None:
    big = np.zeros((80, 128, 3 * 80), np.float32)  # ~9.8 MB > the 8 MiB limit of the test settings
    answer = post_binary(guarded, "/v1/priors", {"scene": {"points": big}}, tokens["participant"])
    assert answer.status_code == 413 and answer.json()["error"]["code"] == "payload_too_large"


def test_scene_given_twice_or_not_at_all(guarded, tokens) -> None:
    both = post_binary(guarded, "/v1/priors", {"scene": make_scene(2), "scene_id": "k-1"}, tokens["participant"])
    neither = guarded.post("/v1/priors", json={}, headers=bearer(tokens["participant"]))
    assert both.status_code == 422 and neither.status_code == 422


def test_malformed_binary_body(guarded, tokens) -> None:
    headers = {**bearer(tokens["participant"]), "content-type": BINARY_MEDIA_TYPE}
    answer = guarded.post("/v1/priors", content=b"\x00" * 20, headers=headers)
    assert answer.status_code == 422 and fields_of(answer) == ["body"]


@pytest.mark.parametrize(
    ("observed", "field"),
    [
        ([{"object_id": 4, "changed": []}], "observed.0.object_id"),
        ([{"object_id": 0, "changed": [1, 9]}], "observed.0.changed"),
        ([{"object_id": 1, "changed": []}, {"object_id": 1, "changed": [2]}], "observed.1.object_id"),
        ([{"object_id": -1, "changed": []}], "observed.0.object_id"),
    ],
)
def test_posterior_observations_naming_unknown_objects(client, tokens, observed, field) -> None:
    body = {"scene": make_scene(4), "observed": observed}
    answer = post_binary(client, "/v1/posteriors", body, tokens["participant"])
    assert answer.status_code == 422 and fields_of(answer) == [field]


@pytest.mark.parametrize(
    ("observation", "field"),
    [
        ({"object_id": 7, "changed": []}, "observation.object_id"),
        ({"object_id": 0, "changed": [4]}, "observation.changed"),
    ],
)
def test_session_observations_naming_unknown_objects(client, tokens, monkeypatch, observation, field) -> None:
    token = tokens["participant"]
    created = post_binary(client, "/v1/sessions", {"scene": make_scene(4)}, token).json()
    predictor = client.app.state.serving.current.predictor
    monkeypatch.setattr(predictor, "posterior", lambda *a, **k: pytest.fail("reached the network"))
    answer = client.post(f"/v1/sessions/{created['session_id']}/observations", json=observation, headers=bearer(token))
    assert answer.status_code == 422 and fields_of(answer) == [field]
    # the refused observation left the session as it was
    state = client.get(f"/v1/sessions/{created['session_id']}", headers=bearer(token)).json()
    assert state["steps"] == 0


# -- found by fuzzing: input that used to reach the network or answer 5xx -------------------------


@pytest.mark.parametrize(
    "scene_id",
    ["bathroom-test-0000/ground-truth", "../episodes", "bathroom-test-0000?format=json", "kitchen\x00", "a b"],
)
def test_scene_ids_outside_the_pattern_are_422_and_never_reach_env(guarded, tokens, scene_id) -> None:
    scenes = guarded.app.state.env_scenes
    original = scenes.fetch

    async def forbidden(*_: object, **__: object) -> None:
        raise AssertionError("a malformed scene id reached the env service")

    scenes.fetch = forbidden
    try:
        for path in ("/v1/priors", "/v1/posteriors", "/v1/sessions"):
            answer = guarded.post(path, json={"scene_id": scene_id}, headers=bearer(tokens["participant"]))
            assert answer.status_code == 422 and fields_of(answer) == ["scene_id"], answer.text
    finally:
        scenes.fetch = original


@pytest.mark.parametrize(
    ("change", "field", "says"),
    [
        ({"centres": np.full((3, 3), 1e300)}, "scene.centres", "metres"),  # FP64: inf once in FP32
        ({"scales": np.full(3, 1e300)}, "scene.scales", "metres"),
        ({"centres": np.full((3, 3), 3e38, np.float32)}, "scene.centres", "metres"),  # made the net NaN
        ({"points": make_scene(3)["points"] * 3.0}, "scene.points", "unit-sized"),  # clouds in metres
        ({"points": make_scene(3)["points"] * 0.05}, "scene.points", "unit-sized"),
        ({"points": make_scene(3)["points"] + 1.0}, "scene.points", "zero-centred"),
    ],
)
def test_clouds_and_placement_outside_the_frame_are_422(guarded, tokens, change, field, says) -> None:
    scene = {**make_scene(3), **change}
    for path in ("/v1/priors", "/v1/posteriors", "/v1/sessions"):
        answer = post_binary(guarded, path, {"scene": scene}, tokens["participant"])
        assert answer.status_code == 422 and fields_of(answer) == [field], answer.text
        assert says in answer.json()["error"]["details"][0]["message"]


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ({"budjet": 5}, "budjet"),  # a typo no longer creates a session without a budget
        ({"budget": "5"}, "budget"),
        ({"budget": True}, "budget"),
        ({"budget": 2.0}, "budget"),
        ({"tau": "0.5"}, "tau"),
    ],
)
def test_unknown_fields_and_coercion_are_refused(guarded, tokens, extra, field) -> None:
    body = {"scene": {k: array_to_wire(v) for k, v in make_scene(3).items()}, **extra}
    answer = guarded.post("/v1/sessions", json=body, headers=bearer(tokens["participant"]))
    assert answer.status_code == 422 and fields_of(answer) == [field], answer.text


def test_rules_over_several_fields_name_each_field(guarded, tokens) -> None:
    token = tokens["participant"]
    both = post_binary(guarded, "/v1/priors", {"scene": make_scene(2), "scene_id": "kitchen-test-0001"}, token)
    assert both.status_code == 422 and fields_of(both) == ["scene_id", "scene"]
    budgets = post_binary(guarded, "/v1/sessions", {"scene": make_scene(2), "budget": 1, "budget_fraction": 0.5}, token)
    assert budgets.status_code == 422 and fields_of(budgets) == ["budget", "budget_fraction"]


@pytest.mark.parametrize(
    ("observation", "field"),
    [
        ({"object_id": 1}, "changed"),
        ({"object_id": "1", "changed": []}, "object_id"),
        ({"object_id": 1, "changed": [], "chnged": [2]}, "chnged"),
    ],
)
def test_observations_are_strict(client, tokens, observation, field) -> None:
    token = tokens["participant"]
    created = post_binary(client, "/v1/sessions", {"scene": make_scene(4)}, token).json()
    answer = client.post(f"/v1/sessions/{created['session_id']}/observations", json=observation, headers=bearer(token))
    assert answer.status_code == 422 and fields_of(answer) == [field], answer.text


def test_a_session_without_a_budget_gets_the_default_of_ten_percent(client, tokens) -> None:
    created = post_binary(client, "/v1/sessions", {"scene": make_scene(20)}, tokens["participant"]).json()
    assert created["budget"] == 2


def test_json_nested_5000_deep_is_422(guarded, tokens) -> None:
    deep = '{"scene_id": ' + "[" * 5000 + "]" * 5000 + "}"
    headers = {**bearer(tokens["participant"]), "content-type": "application/json"}
    answer = guarded.post("/v1/priors", content=deep, headers=headers)
    assert answer.status_code == 422 and "error" in answer.json()


def test_a_participant_over_the_rate_gets_429_with_retry_after(model_settings, tokens) -> None:
    from services.model.main import create_app
    from tests.model._api_data import wait_ready

    settings = model_settings.model_copy(update={"inference_per_minute": 6.0, "inference_burst": 2})
    with TestClient(create_app(settings)) as limited:
        wait_ready(limited)
        body = {"scene": make_scene(2)}
        answers = [post_binary(limited, "/v1/priors", body, tokens["participant"]) for _ in range(3)]
        assert [a.status_code for a in answers] == [200, 200, 429]
        assert answers[2].json()["error"]["code"] == "too_many_requests"
        assert 1 <= int(answers[2].headers["retry-after"]) <= 10
        # limits are per token: another participant, and the system's own evaluator, still get answers
        assert post_binary(limited, "/v1/priors", body, tokens["participant2"]).status_code == 200
        assert all(post_binary(limited, "/v1/priors", body, tokens["evaluator"]).status_code == 200 for _ in range(3))
        # a token an admin issued with limits of its own (training through the gym env) meets those instead
        trainer = issue_token(
            settings.auth_secret.get_secret_value(), "alice", ["participant"], limits=TokenLimits(600.0, 5, 8)
        )
        assert all(post_binary(limited, "/v1/priors", body, trainer).status_code == 200 for _ in range(5))
        beyond = post_binary(limited, "/v1/priors", body, trainer)
        assert beyond.status_code == 429 and "600 inference requests per minute" in beyond.json()["error"]["message"]


def test_token_limits_are_signed_with_the_token() -> None:
    secret = "s" * 32
    token = issue_token(secret, "alice", ["participant"], limits=TokenLimits(6000.0, 100, 8))
    assert verify_token(secret, token).limits == TokenLimits(6000.0, 100, 8)
    assert verify_token(secret, issue_token(secret, "bob", ["participant"])).limits is None
    head, payload, signature = token.split(".")
    claims = json.loads(base64.urlsafe_b64decode(payload + "=" * (-len(payload) % 4)))
    claims["lim"]["pm"] = 10**9  # a holder raising its own limit breaks the signature
    forged = base64.urlsafe_b64encode(json.dumps(claims).encode()).rstrip(b"=").decode()
    with pytest.raises(ApiError) as refused:
        verify_token(secret, f"{head}.{forged}.{signature}")
    assert refused.value.code == "invalid_token"
    with pytest.raises(ValueError):
        issue_token(secret, "carol", ["participant"], limits=TokenLimits(0.0, 1, 1))
