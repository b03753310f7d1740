"""Fixtures of the model-service API tests: tiny-network settings, an in-process app, inline scenes."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from _api_data import wait_ready
from fastapi.testclient import TestClient

from services.model.config import ModelSettings
from services.model.main import create_app


@pytest.fixture
def model_settings(redis_url: str, auth_secret: str, tmp_path: Path) -> ModelSettings:
    return ModelSettings(
        redis_url=redis_url,
        auth_secret=auth_secret,
        store=tmp_path / "models",
        require_env=False,
        env_url="http://127.0.0.1:9",
        init_preset="tiny",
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
