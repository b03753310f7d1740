"""Fixtures of the model-service API tests: tiny-network settings, an in-process app, inline scenes,
and the real env service (a process) with replay written by playing its episodes."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from services.common.clients.env import EnvClient
from services.model.config import ModelSettings
from services.model.main import create_app
from tests.model._api_data import wait_ready
from tests.model._env_data import Replay, play_episodes


@pytest.fixture
def model_settings(redis_url: str, auth_secret: str, tmp_path: Path) -> ModelSettings:
    """For in-process tests on inline scenes only (128-point clouds, made in the test): they never ask
    the env service for anything, so it is neither started nor counted in /readyz. A test that
    fetches a scene by id or trains on replay takes the real env (``env``) and copies these settings
    with its URL, ``require_env=True`` and 2048-point networks (what the env serves)."""
    return ModelSettings(
        redis_url=redis_url,
        auth_secret=auth_secret,
        store=tmp_path / "models",
        require_env=False,
        env_url="http://127.0.0.1:9",  # nothing listens there: a stray env call fails loudly
        init_preset="tiny",
        shipped_dir=None,  # a fresh store here is a tiny random init, whatever the repository ships
        threads=1,
        job_threads=1,
        max_objects=80,
        max_body_bytes=8 * 1024 * 1024,
    )


@pytest.fixture
def client(model_settings: ModelSettings) -> Iterator[TestClient]:
    with TestClient(create_app(model_settings)) as test_client:
        wait_ready(test_client)
        yield test_client


@pytest.fixture
def env(start_service):  # noqa: ANN201 - a ServiceHandle of tests/conftest.py
    """The real env service (``python -m services.env``) on the run's shared benchmark cache. Services
    started later in the test get its URL (IFR_ENV_URL)."""
    return start_service("env")


@pytest.fixture
def explorer(env, tokens: dict[str, str]) -> Iterator[EnvClient]:
    """An evaluator's client of the real env service: may name replay streams, read ground truth."""
    with EnvClient(env.url, tokens["evaluator"]) as client:
        yield client


@pytest.fixture
def play_replay(explorer: EnvClient) -> Callable[..., Replay]:
    """``play_replay(stream, scene_ids, negatives=8) -> Replay``: one real env episode per scene that
    names ``stream``, so the env service itself appends the replay records (see _env_data)."""

    def play(stream: str, scene_ids: list[str], negatives: int = 8) -> Replay:
        return play_episodes(explorer, stream, scene_ids, negatives=negatives)

    return play
