"""/v1/scenes: listing and pagination, the agent's view in JSON and binary (never any ground truth),
and the evaluator-only ground truth."""

from __future__ import annotations

import json

import httpx
import numpy as np
from fastapi.testclient import TestClient

from services.common.auth import issue_token
from services.common.codec import BINARY_MEDIA_TYPE, unpack
from services.common.schemas.scenes import GroundTruth, SceneView
from services.env.benchmark.grammar import by_name
from services.env.benchmark.store import BenchmarkStore

VIEW_KEYS = {"scene_id", "room_type", "split", "num_objects", "object_ids", "points", "centres", "scales"}
GROUND_TRUTH_WORDS = ("category", "variant", "initial_state", "relation", "responder", "trigger", "isToggled")


def _error_code(response: httpx.Response) -> str:
    return response.json()["error"]["code"]


def test_listing_needs_a_token(api: TestClient) -> None:
    response = api.get("/v1/scenes")
    assert response.status_code == 401
    assert _error_code(response) == "missing_token"
    assert response.headers["x-request-id"]


def test_a_token_signed_with_another_secret_is_401(api: TestClient) -> None:
    forged = issue_token("not-the-service-secret-at-all", "mallory", ["admin"])
    response = api.get("/v1/scenes", headers={"authorization": f"Bearer {forged}"})
    assert response.status_code == 401
    assert _error_code(response) == "invalid_token"


def test_listing_filters_by_split_and_room_type(api: TestClient, auth: dict, store: BenchmarkStore) -> None:
    response = api.get(
        "/v1/scenes", params={"split": "test", "room_type": "bathroom", "limit": 500}, headers=auth["participant"]
    )
    assert response.status_code == 200
    items = response.json()["items"]
    expected = {s.scene_id for s in store.list_scenes(room_type="bathroom", split="test")}
    assert {i["scene_id"] for i in items} == expected
    assert all(i["split"] == "test" and i["room_type"] == "bathroom" and i["num_objects"] >= 1 for i in items)


def test_pages_cover_every_scene_once(api: TestClient, auth: dict, store: BenchmarkStore) -> None:
    seen: list[str] = []
    token = None
    while True:
        params = {"split": "ood", "limit": 7, **({"page_token": token} if token else {})}
        page = api.get("/v1/scenes", params=params, headers=auth["participant"]).json()
        assert len(page["items"]) <= 7
        seen += [i["scene_id"] for i in page["items"]]
        token = page["next_page_token"]
        if token is None:
            break
    assert seen == sorted({s.scene_id for s in store.list_scenes(split="ood")})


def test_listing_rejects_bad_parameters(api: TestClient, auth: dict) -> None:
    made_up = {"page_token": "zzz-made-up"}  # once answered as an empty page, as if the listing had ended
    for params in ({"limit": 0}, {"split": "validation"}, {"room_type": "garage"}, made_up):
        response = api.get("/v1/scenes", params=params, headers=auth["participant"])
        assert response.status_code == 422, params
        assert _error_code(response) == "validation_error"


def test_scene_json_is_what_the_agent_may_see(
    api: TestClient, auth: dict, store: BenchmarkStore, scene_id: str
) -> None:
    response = api.get(f"/v1/scenes/{scene_id}", headers=auth["participant"])
    assert response.status_code == 200
    body = response.json()
    assert set(body) == VIEW_KEYS
    assert not any(word in response.text for word in GROUND_TRUTH_WORDS)
    scene = store.load(scene_id)
    n = scene.num_objects
    assert body["object_ids"] == list(range(n))
    assert body["points"]["datatype"] == "FP32" and body["points"]["shape"] == [n, 2048, 3]
    assert body["centres"]["shape"] == [n, 3] and body["scales"]["shape"] == [n]
    view = SceneView.model_validate(body)
    np.testing.assert_array_equal(view.points, scene.points)
    np.testing.assert_array_equal(view.scales, scene.scales)


def test_scene_binary_holds_the_same_and_no_ground_truth(api: TestClient, auth: dict, scene_id: str) -> None:
    by_header = api.get(f"/v1/scenes/{scene_id}", headers={**auth["participant"], "accept": BINARY_MEDIA_TYPE})
    by_query = api.get(f"/v1/scenes/{scene_id}", params={"format": "binary"}, headers=auth["participant"])
    assert by_header.status_code == by_query.status_code == 200
    assert by_header.headers["content-type"] == BINARY_MEDIA_TYPE
    assert by_header.content == by_query.content
    header = json.loads(by_header.content[8 : 8 + int.from_bytes(by_header.content[:8], "little")])
    skeleton = header["__metadata__"]["ifr.json"]
    assert not any(word in skeleton for word in GROUND_TRUTH_WORDS)
    document = unpack(by_header.content)
    assert set(document) == VIEW_KEYS
    as_json = SceneView.model_validate(api.get(f"/v1/scenes/{scene_id}", headers=auth["participant"]).json())
    np.testing.assert_array_equal(document["points"], as_json.points)
    assert document["points"].dtype == np.float32


def test_unknown_scene_is_404(api: TestClient, auth: dict) -> None:
    for path in ("/v1/scenes/kitchen-train-9999", "/v1/scenes/kitchen-train-9999/ground-truth"):
        response = api.get(path, headers=auth["admin"])
        assert response.status_code == 404
        assert _error_code(response) == "scene_not_found"
        assert [d["field"] for d in response.json()["error"]["details"]] == ["scene_id"]


def test_bad_format_is_422(api: TestClient, auth: dict, scene_id: str) -> None:
    response = api.get(f"/v1/scenes/{scene_id}", params={"format": "xml"}, headers=auth["participant"])
    assert response.status_code == 422


def test_ground_truth_needs_an_evaluator(api: TestClient, auth: dict, scene_id: str) -> None:
    path = f"/v1/scenes/{scene_id}/ground-truth"
    assert api.get(path).status_code == 401
    refused = api.get(path, headers=auth["participant"])
    assert refused.status_code == 403
    assert _error_code(refused) == "insufficient_scope"
    for role in ("evaluator", "admin"):
        assert api.get(path, headers=auth[role]).status_code == 200


def test_ground_truth_matches_the_scene(api: TestClient, auth: dict, store: BenchmarkStore, scene_id: str) -> None:
    truth = GroundTruth.model_validate(api.get(f"/v1/scenes/{scene_id}/ground-truth", headers=auth["evaluator"]).json())
    scene = store.load(scene_id)
    assert [o.category for o in truth.objects] == [o.category for o in scene.objects]
    assert {(r.trigger, r.responder) for r in truth.relations} == {(r.trigger, r.responder) for r in scene.relations}
    np.testing.assert_array_equal(truth.adjacency, scene.adjacency())


def test_ground_truth_carries_each_relations_kind(api: TestClient, auth: dict, scene_id: str) -> None:
    """The evaluation's breakdown by kind reads it from the wire, so every relation names its kind, the
    grammar's: a switch and its lamp or a self relation are one-to-one, a brush and the toilet many-to-many."""
    body = api.get(f"/v1/scenes/{scene_id}/ground-truth", headers=auth["evaluator"]).json()
    kinds = {r["type"]: r["kind"] for r in body["relations"]}
    assert set(kinds.values()) == {"one_to_one", "many_to_many"}  # this scene has both
    grammar = by_name()
    assert all(kind == grammar[type_name].kind for type_name, kind in kinds.items())
    known = {
        "LightSwitch->CeilingLamp": "one_to_one",
        "Faucet->Faucet": "one_to_one",
        "ScrubBrush->Toilet": "many_to_many",
        "ToiletPaperHanger->ToiletPaper": "many_to_many",
    }
    assert {t: kinds[t] for t in known if t in kinds} == known  # the fixture's scene holds all four
    relation = api.get("/openapi.json").json()["components"]["schemas"]["RelationTruth"]
    assert "kind" in relation["required"]
    assert relation["properties"]["kind"]["enum"] == ["one_to_one", "many_to_many"]
    assert "many_to_many" in relation["properties"]["kind"]["description"]


def test_openapi_documents_the_binary_encoding(api: TestClient) -> None:
    schema = api.get("/openapi.json").json()
    content = schema["paths"]["/v1/scenes/{scene_id}"]["get"]["responses"]["200"]["content"]
    assert {"application/json", BINARY_MEDIA_TYPE} <= set(content)
    points = schema["components"]["schemas"]["SceneView"]["properties"]["points"]
    assert "FP32 [N, 2048, 3]" in points["description"]


def test_ready_reports_redis_and_the_benchmark_store(api: TestClient) -> None:
    ready = api.get("/readyz")
    assert ready.status_code == 200
    assert ready.json()["checks"] == {"redis": "ok", "benchmark": "ok"}
