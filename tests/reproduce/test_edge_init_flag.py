"""The model service's per-request ``edge_init`` (the edge-initialisation ablation and
Abla-NoBinaryPrior): the version's own edges by default, another initialisation when asked, 422 for
an unknown one. In process, on inline scenes (no env needed)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from services.common.codec import BINARY_MEDIA_TYPE, pack, unpack
from services.model.config import ModelSettings
from services.model.main import create_app
from tests.model._api_data import bearer, make_scene, wait_ready

BINARY = {"content-type": BINARY_MEDIA_TYPE, "accept": BINARY_MEDIA_TYPE}


@pytest.fixture
def client(redis_url: str, auth_secret: str, tmp_path: Path) -> Iterator[TestClient]:
    settings = ModelSettings(
        redis_url=redis_url,
        auth_secret=auth_secret,
        store=tmp_path / "models",
        require_env=False,
        env_url="http://127.0.0.1:9",
        init_preset="tiny",
        shipped_dir=None,  # a tiny random init, whatever the repository ships
        threads=1,
        job_threads=1,
    )
    with TestClient(create_app(settings)) as test_client:
        wait_ready(test_client)
        yield test_client


def post(client: TestClient, token: str, route: str, body: dict) -> dict:
    answer = client.post(route, content=pack(body), headers={**bearer(token), **BINARY})
    assert answer.status_code == 200, answer.text
    return unpack(answer.content)


def test_edge_init_changes_the_beliefs_only_when_it_differs(client, tokens) -> None:  # noqa: ANN001
    token = tokens["participant"]
    scene = make_scene(7, seed=3)
    default = post(client, token, "/v1/priors", {"scene": scene})["scene_prior"]
    same = post(client, token, "/v1/priors", {"scene": scene, "edge_init": {"mode": "br_prior", "gamma": 0.6}})
    np.testing.assert_allclose(same["scene_prior"], default, atol=1e-6)
    ones = post(client, token, "/v1/priors", {"scene": scene, "edge_init": {"mode": "all_ones"}})["scene_prior"]
    assert np.abs(ones - default).max() > 1e-4
    observed = [{"object_id": 2, "changed": [1, 4]}]
    posterior = post(
        client,
        token,
        "/v1/posteriors",
        {"scene": scene, "observed": observed, "edge_init": {"mode": "distance_only", "gamma": 0.4}},
    )
    plain = post(client, token, "/v1/posteriors", {"scene": scene, "observed": observed})
    assert np.abs(posterior["posterior"] - plain["posterior"]).max() > 1e-4
    np.testing.assert_array_equal(posterior["posterior"][2], np.isin(np.arange(7), [1, 4]).astype(np.float32))


def test_unknown_edge_init_is_a_422_naming_the_field(client, tokens) -> None:  # noqa: ANN001
    answer = client.post(
        "/v1/priors",
        content=pack({"scene": make_scene(3), "edge_init": {"mode": "magic"}}),
        headers={**bearer(tokens["participant"]), **BINARY},
    )
    assert answer.status_code == 422
    assert any("edge_init" in d["field"] for d in answer.json()["error"]["details"])
