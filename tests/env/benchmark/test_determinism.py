"""Regeneration gives identical bytes, in another directory and another process order."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.env.benchmark.pointcloud import sample_variant, stable_seed
from services.env.benchmark.store import BenchmarkStore


def test_regenerated_scene_files_are_byte_identical(tmp_path: Path, store: BenchmarkStore) -> None:
    sid = "bedroom-train-0002"
    store.load(sid)
    fresh = BenchmarkStore(tmp_path / "again")
    fresh.load("kitchen-test-0005")  # a different history of cached variants must not matter
    fresh.load(sid)
    assert fresh.scene_path(sid).read_bytes() == store.scene_path(sid).read_bytes()


def test_variant_clouds_are_deterministic() -> None:
    a, b = sample_variant("StoveKnob/03"), sample_variant("StoveKnob/03")
    assert np.array_equal(a, b)
    assert not np.array_equal(a, sample_variant("StoveKnob/04"))


def test_stable_seed_is_the_same_in_another_process() -> None:
    import subprocess
    import sys

    code = "from services.env.benchmark.pointcloud import stable_seed; print(stable_seed('scene', 'kitchen', 1))"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={"PYTHONHASHSEED": "7", "PATH": ""},
        cwd=Path(__file__).parents[3],
    )
    assert int(out.stdout) == stable_seed("scene", "kitchen", 1)
    assert stable_seed("a", 1) != stable_seed("a", 2)
