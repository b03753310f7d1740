"""Fixtures of the env service's tests: settings against the test Redis, an in-process app (lifespan
run by TestClient), bearer headers per role, and a few small scenes of the shared benchmark."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from services.env.benchmark.store import BenchmarkStore
from services.env.config import EnvSettings
from services.env.main import create_app


@pytest.fixture(scope="session")
def store(data_dir: Path) -> BenchmarkStore:
    return BenchmarkStore(data_dir)


@pytest.fixture(scope="session")
def small_scene_ids(store: BenchmarkStore) -> list[str]:
    """Three train scenes with the fewest objects: cheap to load, quick to play through. One room
    type only: without the shipped catalogue, listing runs every listed scene's layout."""
    train = sorted(store.list_scenes(split="train", room_type="bathroom"), key=lambda s: (s.num_objects, s.scene_id))
    return [s.scene_id for s in train[:3]]


@pytest.fixture(scope="session")
def scene_id(small_scene_ids: list[str]) -> str:
    return small_scene_ids[0]


@pytest.fixture
def env_settings(redis_url: str, auth_secret: str, data_dir: Path) -> EnvSettings:
    return EnvSettings(redis_url=redis_url, auth_secret=auth_secret, data_dir=data_dir)  # type: ignore[arg-type]


@pytest.fixture
def api(env_settings: EnvSettings) -> Iterator[TestClient]:
    with TestClient(create_app(env_settings)) as client:
        yield client


@pytest.fixture(scope="session")
def auth(tokens: dict[str, str]) -> dict[str, dict[str, str]]:
    """role -> headers carrying that role's bearer token."""
    return {role: {"authorization": f"Bearer {token}"} for role, token in tokens.items()}
