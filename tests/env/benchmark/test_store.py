"""The store contract: ids, listing, loading from the cache, atomic safetensors files."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from services.env.benchmark.scene import Scene
from services.env.benchmark.store import BenchmarkStore, default_data_dir


def test_listing_covers_the_benchmark_without_building(tmp_path: Path) -> None:
    store = BenchmarkStore(tmp_path)
    start = time.perf_counter()
    scenes = store.list_scenes()
    assert time.perf_counter() - start < 5.0
    assert len(scenes) == 1260
    assert [s.scene_id for s in scenes] == sorted(s.scene_id for s in scenes)
    assert len(store.list_scenes("kitchen", "train")) == 210
    assert len(store.list_scenes("kitchen", "test")) == 90
    assert len(store.list_scenes(split="ood")) == 60
    assert not (tmp_path / "scenes").exists() or not list((tmp_path / "scenes").rglob("*.safetensors"))


def test_shipped_catalogue_matches_fresh_layouts() -> None:
    from services.env.benchmark.catalogue import shipped_counts
    from services.env.benchmark.compose import compose

    counts = shipped_counts()
    assert len(counts) == 1260
    for sid in ("kitchen-train-0007", "bathroom-ood-0002", "living_room-test-0011"):
        room_type, split, index = BenchmarkStore(".").parse(sid)
        assert counts[sid] == len(compose(room_type, split, index, 0)[0].items)


def test_scene_arrays_and_ids(scenes: list[Scene]) -> None:
    for scene in scenes:
        n = scene.num_objects
        assert scene.points.shape == (n, 2048, 3) and scene.points.dtype == np.float32
        assert scene.centres.shape == (n, 3) and scene.centres.dtype == np.float32
        assert scene.scales.shape == (n,) and scene.scales.dtype == np.float32
        assert [o.id for o in scene.objects] == list(range(n))
        assert scene.adjacency().shape == (n, n)
        assert scene.adjacency().sum() == len(scene.relations)
        assert scene.scene_id == f"{scene.room_type}-{scene.split}-{scene.index:04d}"


def test_load_is_fast_and_faithful(store: BenchmarkStore, scenes: list[Scene]) -> None:
    for scene in scenes:
        times = []
        for _ in range(5):
            start = time.perf_counter()
            again = store.load(scene.scene_id)
            times.append(time.perf_counter() - start)
        assert sorted(times)[2] < 0.02
        assert again.objects == scene.objects and again.relations == scene.relations
        assert np.array_equal(again.points, scene.points) and np.array_equal(again.centres, scene.centres)


@pytest.mark.parametrize(
    "bad",
    [
        "kitchen-train-0210",
        "kitchen-ood-0015",
        "garage-train-0000",
        "kitchen-train-7",
        "kitchen-train-0000-s3",
        "",
    ],
)
def test_unknown_ids_raise_key_error(store: BenchmarkStore, bad: str) -> None:
    with pytest.raises(KeyError):
        store.load(bad)


def test_files_are_safetensors_and_json_only(store: BenchmarkStore, scenes: list[Scene]) -> None:
    files = [p for p in store.data_dir.rglob("*") if p.is_file()]
    assert files
    assert all(p.suffix in (".safetensors", ".json") for p in files), {p.suffix for p in files}
    assert not any(p.name.endswith(".tmp") for p in files)
    path = store.scene_path(scenes[0].scene_id)
    header_len = int.from_bytes(path.read_bytes()[:8], "little")
    header = json.loads(path.read_bytes()[8 : 8 + header_len])
    assert set(header) >= {"points", "centres", "scales", "__metadata__"}


def test_other_seeds_get_their_own_ids(tmp_path: Path) -> None:
    store = BenchmarkStore(tmp_path, seed=3)
    scene = store.load("bathroom-train-0000-s3")
    assert scene.seed == 3 and scene.scene_id.endswith("-s3")
    with pytest.raises(KeyError):
        store.load("bathroom-train-0000")


def test_default_data_dir(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("IFR_DATA_DIR", "/somewhere/else")
    assert default_data_dir() == Path("/somewhere/else")
    monkeypatch.delenv("IFR_DATA_DIR")
    assert default_data_dir() == Path("var/data")
