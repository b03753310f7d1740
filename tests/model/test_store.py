"""The model store (atomic versions, the promoted pointer) and promotion over HTTP with a hot swap."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.model import store as store_module
from services.model.bundle import ModelBundle
from services.model.store import ModelStore, UnknownVersion, VersionMeta
from services.nets.config import NetConfig
from tests.model._api_data import bearer, make_scene


def meta(name: str, trained: bool = True) -> VersionMeta:
    return VersionMeta(version=name, trained=trained, created_at=time.time(), config=NetConfig.tiny().to_dict())


def test_versions_are_listed_loaded_and_promoted(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    assert store.list() == [] and store.promoted() is None
    store.add(ModelBundle.random_init(NetConfig.tiny(), seed=0), meta("a", trained=False))
    store.add(ModelBundle.random_init(NetConfig.tiny(), seed=1), meta("b"))
    assert [m.version for m in store.list()] == ["a", "b"]
    loaded = store.load("b")
    assert loaded.version == "b" and loaded.trained is True and loaded.config == NetConfig.tiny()
    store.promote("b")
    assert ModelStore(tmp_path).promoted() == "b"  # a second reader (replica, restart) sees it
    with pytest.raises(UnknownVersion):
        store.promote("c")
    with pytest.raises(FileExistsError):
        store.add(ModelBundle.random_init(NetConfig.tiny()), meta("a"))
    with pytest.raises(UnknownVersion):
        store.load("../escape")


def test_a_failed_write_leaves_no_version_behind(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = ModelStore(tmp_path)

    def crash(bundle: ModelBundle, directory: Path) -> None:
        directory.mkdir(parents=True)
        (directory / "weights.safetensors").write_bytes(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(store_module, "save_bundle", crash)
    with pytest.raises(OSError):
        store.add(ModelBundle.random_init(NetConfig.tiny()), meta("broken"))
    assert store.list() == [] and not store.exists("broken")
    assert list(store.versions_dir.iterdir()) == []


def test_promotion_needs_an_admin_and_a_known_version(client, tokens) -> None:
    store: ModelStore = client.app.state.serving.store
    store.add(ModelBundle.random_init(NetConfig.tiny(), seed=1), meta("v2"))
    for who in ("participant", "evaluator"):
        assert client.post("/v1/models/v2/promote", headers=bearer(tokens[who])).status_code == 403
    assert client.post("/v1/models/nope/promote", headers=bearer(tokens["admin"])).status_code == 404
    promoted = client.post("/v1/models/v2/promote", headers=bearer(tokens["admin"])).json()
    assert promoted["promoted"] is True and promoted["version"] == "v2"
    page = client.get("/v1/models", params={"limit": 1}, headers=bearer(tokens["participant"])).json()
    assert len(page["items"]) == 1 and page["promoted"] == "v2" and page["serving"] == "v2"
    rest = client.get(
        "/v1/models", params={"page_token": page["next_page_token"]}, headers=bearer(tokens["participant"])
    ).json()
    assert [m["version"] for m in rest["items"]] == ["v2"] and rest["next_page_token"] is None


def test_hot_swap_under_concurrent_requests_fails_none(start_service, service_env, env, tokens) -> None:
    # deployed as it runs: after the real env service (IFR_ENV_URL), counted in /readyz
    # four threads of one participant, as fast as they can: above the per-token limits, which are not
    # what this test is about
    unlimited = {
        "IFR_MODEL_INFERENCE_PER_MINUTE": "1000000",
        "IFR_MODEL_INFERENCE_BURST": "1000",
        "IFR_MODEL_INFERENCE_IN_FLIGHT": "8",
    }
    model = start_service("model", extra_env={"IFR_MODEL_INIT_PRESET": "tiny", **unlimited})
    store = ModelStore(Path(service_env["IFR_MODEL_STORE"]))
    store.add(ModelBundle.random_init(NetConfig.tiny(), seed=1), meta("v-hot"))
    old = ModelClient(model.url, tokens["admin"]).models().serving
    seen: list[str] = []
    failures: list[BaseException] = []
    done = threading.Event()

    def hammer(seed: int) -> None:
        client = ModelClient(model.url, tokens["participant"])
        k = 0
        while not done.is_set():
            try:
                # fresh clouds each time: every request runs the encoder, not only the cache
                seen.append(client.prior(scene=make_scene(8, seed=1000 * seed + k)).model_version)
            except (ApiError, OSError) as exc:
                failures.append(exc)
            k += 1

    threads = [threading.Thread(target=hammer, args=(s,)) for s in range(4)]
    def answered(version: str, at_least: int = 3, timeout: float = 60.0) -> None:
        """Until ``version`` has answered ``at_least`` more requests (bounded)."""
        start, deadline = seen.count(version), time.monotonic() + timeout
        while seen.count(version) < start + at_least and not failures and time.monotonic() < deadline:
            time.sleep(0.02)

    for t in threads:
        t.start()
    answered(old)
    admin = ModelClient(model.url, tokens["admin"])
    admin.promote("v-hot")
    answered("v-hot")
    admin.promote(old)
    answered(old)
    done.set()
    for t in threads:
        t.join(10)
    assert failures == []
    assert {old, "v-hot"} <= set(seen) and len(seen) > 20
    assert ModelClient(model.url, tokens["participant"]).prior(scene=make_scene(2)).model_version == old


def test_random_init_is_one_version_per_config_and_seed_with_the_weights_a_job_starts_from(client, tokens) -> None:
    store: ModelStore = client.app.state.serving.store
    body = {"net_config": {"preset": "tiny", "edge_init": "all_ones"}, "seed": 3}
    assert client.post("/v1/models/random-init", json=body, headers=bearer(tokens["participant"])).status_code == 403
    first = client.post("/v1/models/random-init", json=body, headers=bearer(tokens["evaluator"]))
    again = client.post("/v1/models/random-init", json=body, headers=bearer(tokens["evaluator"]))
    assert (first.status_code, again.status_code) == (201, 201)
    version = first.json()["version"]
    assert again.json()["version"] == version and first.json()["trained"] is False
    assert first.json()["config"]["edge_init"] == "all_ones"
    other = client.post("/v1/models/random-init", json={**body, "seed": 4}, headers=bearer(tokens["evaluator"]))
    assert other.json()["version"] != version
    expected = ModelBundle.random_init(NetConfig.tiny(edge_init="all_ones"), seed=3).state_dict()
    loaded = store.load(version).state_dict()
    assert all(bool((loaded[k] == expected[k]).all()) for k in expected)
    typo = client.post(
        "/v1/models/random-init",
        json={"net_config": {"preset": "tiny", "edge_inti": 1}},
        headers=bearer(tokens["evaluator"]),
    )
    assert typo.status_code == 422 and "edge_inti" in typo.text
    huge = {"net_config": {"preset": "tiny", "sa_mlps": [[1 << 20] * 3] * 4}}
    refused = client.post("/v1/models/random-init", json=huge, headers=bearer(tokens["evaluator"]))
    assert refused.status_code == 422 and "sa_mlps" in refused.text  # never allocated
