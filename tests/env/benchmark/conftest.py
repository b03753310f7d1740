"""Shared fixtures: one cold cache per test session, with a handful of real scenes built in it. (The
run's shared cache, ``data_dir`` of tests/conftest.py, is the one services started by tests build their
scenes in, on first use.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from services.env.benchmark.scene import Scene
from services.env.benchmark.store import BenchmarkStore

SAMPLE_IDS = ("kitchen-train-0000", "bathroom-test-0001", "bedroom-train-0002", "living_room-ood-0003")


@pytest.fixture(scope="session")
def cold_data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("ifr-data")


@pytest.fixture(scope="session")
def store(cold_data_dir: Path) -> BenchmarkStore:
    return BenchmarkStore(cold_data_dir)


@pytest.fixture(scope="session")
def scenes(store: BenchmarkStore) -> list[Scene]:
    return [store.load(sid) for sid in SAMPLE_IDS]
