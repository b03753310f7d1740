"""The shipped model: exported from a store version byte for byte the same every time, served by a
fresh store as a trained version with its model card; without it, a fresh store stays a random init."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import torch
from fastapi.testclient import TestClient
from safetensors.torch import load_file

from services.common.codec import array_to_wire
from services.model import shipped
from services.model.bundle import ModelBundle
from services.model.config import ModelSettings
from services.model.main import create_app
from services.model.store import ModelStore, VersionMeta
from services.model.training import train_br
from services.nets.config import NetConfig
from tests.model._api_data import bearer, make_scene, wait_ready
from tests.model._model_data import trajectory
from tests.nets._nets_data import randomise_bn

TINY = NetConfig.tiny()


def trained_store(root: Path) -> tuple[ModelStore, str]:
    bundle = ModelBundle.random_init(TINY, seed=3)
    train_br(bundle, [trajectory(f"s{k}", 6, TINY.n_points, k) for k in range(3)], epochs=2, seed=0)
    randomise_bn(bundle.sr)
    store = ModelStore(root)
    meta = VersionMeta(
        "job-20261215T200000-abcdef",
        True,
        1_765_000_000.0,
        config=TINY.to_dict(),
        metrics={"br_heldout_f1": 0.5},
        card={"replay": {"stream": "bathroom", "records": 12}},
    )
    store.add(bundle, meta)
    return store, meta.version


def test_export_is_deterministic_and_loses_little_to_float16(tmp_path: Path) -> None:
    store, version = trained_store(tmp_path / "store")
    card = {"data_version": "v1-seed0", "training_command": "ifr run start --room bathroom", "code_version": "abc"}
    a, b = tmp_path / "a", tmp_path / "b"
    shipped.export(store, version, a, card)
    time.sleep(0.01)
    written = shipped.export(store, version, b, card)
    for name in (shipped.WEIGHTS, shipped.CONFIG, shipped.CARD):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert written["heldout"]["br_heldout_f1"] == 0.5 and written["replay"]["records"] == 12
    assert written["weights_dtype"] == "float16" and written["data_version"] == "v1-seed0"
    # float16 weights (half the bytes), and priors within float16 rounding of the original
    stored = load_file(str(a / shipped.WEIGHTS))
    assert {v.dtype for v in stored.values() if v.is_floating_point()} == {torch.float16}
    assert shipped.half_precision_error(store.load(version)) < 5e-3


def test_a_fresh_store_serves_the_shipped_model_with_its_card(
    model_settings: ModelSettings, tmp_path: Path, tokens
) -> None:
    store, version = trained_store(tmp_path / "origin")
    directory = tmp_path / "shipped"
    shipped.export(store, version, directory, {"data_version": "v1-seed0", "training_command": "make ship"})
    settings = model_settings.model_copy(update={"shipped_dir": directory, "store": tmp_path / "fresh"})
    with TestClient(create_app(settings)) as client:
        wait_ready(client)
        ready = client.get("/readyz").json()["info"]
        assert ready["model_version"] == version and ready["trained"] is True, ready
        got = client.get(f"/v1/models/{version}", headers=bearer(tokens["participant"])).json()
        assert got["trained"] is True and got["promoted"] is True
        assert got["card"]["data_version"] == "v1-seed0" and got["card"]["training_command"] == "make ship"
        assert got["card"]["heldout"]["br_heldout_f1"] == 0.5
        scene = make_scene(5, TINY.n_points)
        body = {"scene": {k: array_to_wire(v) for k, v in scene.items()}}
        prior = client.post("/v1/priors", json=body, headers=bearer(tokens["participant"])).json()
        assert prior["model_version"] == version and prior["trained"] is True
        # the served R^b is the exported model's, through float16 weights
        with torch.no_grad():
            expected = torch.sigmoid(shipped.halved(store.load(version)).br(torch.from_numpy(scene["points"])))
        served = np.reshape(prior["binary_prior"]["data"], (5, 5))
        np.testing.assert_allclose(served, expected.numpy(), atol=2e-3)


def test_without_a_shipped_model_a_fresh_store_is_a_random_init(
    model_settings: ModelSettings, tmp_path: Path, tokens
) -> None:
    settings = model_settings.model_copy(update={"shipped_dir": tmp_path / "absent"})
    with TestClient(create_app(settings)) as client:
        wait_ready(client)
        ready = client.get("/readyz").json()["info"]
        assert ready["trained"] is False and ready["model_version"].startswith("init-")
        got = client.get(f"/v1/models/{ready['model_version']}", headers=bearer(tokens["participant"])).json()
        assert got["card"] is None


def test_shipped_specialists_are_installed_and_routed_beside_the_default(
    model_settings: ModelSettings, tmp_path: Path, tokens
) -> None:
    store, version = trained_store(tmp_path / "origin")
    directory = tmp_path / "shipped"
    shipped.export(store, version, directory / "default", {"training_command": "generalist"})
    shipped.export(store, version, directory / "bathroom", {"training_command": "bathroom specialist"})
    assert sorted(shipped.shipped_models(directory)) == ["bathroom", "default"]
    settings = model_settings.model_copy(update={"shipped_dir": directory, "store": tmp_path / "fresh"})
    with TestClient(create_app(settings)) as client:
        wait_ready(client)
        page = client.get("/v1/models", headers=bearer(tokens["participant"])).json()
        assert page["promoted"] == version and page["routes"] == {"bathroom": version}
        log = client.get("/v1/models/promotions", headers=bearer(tokens["evaluator"])).json()["items"]
        assert {(p["room_type"], p["by"]) for p in log} == {(None, "install"), ("bathroom", "install")}


def test_a_refreshed_card_carries_the_calibration_and_leaves_the_weights(tmp_path: Path) -> None:
    store, version = trained_store(tmp_path / "origin")
    directory = tmp_path / "shipped" / "bathroom"
    shipped.export(store, version, directory, {"training_command": "specialist"})
    weights = (directory / shipped.WEIGHTS).read_bytes()
    calibration = {
        "prior": {"method": "temperature", "params": [2.0]},
        "posterior": {"method": "identity", "params": []},
    }
    store.set_card(version, calibration=calibration)
    card = shipped.refresh_card(directory, store, version)
    assert card["calibration"] == calibration and card["training_command"] == "specialist"
    assert (directory / shipped.WEIGHTS).read_bytes() == weights
    with pytest.raises(ValueError, match="ships"):
        shipped.refresh_card(directory, store, "another-version")
