"""Point-cloud invariants: 2,048 finite points, centred, unit bounding-box diagonal, area-uniform."""

from __future__ import annotations

import numpy as np
import trimesh

from services.env.benchmark.categories import CATEGORIES, VARIANTS_PER_CATEGORY
from services.env.benchmark.pointcloud import NUM_POINTS, sample_surface, sample_variant, variant_shape
from services.env.benchmark.scene import Scene


def _check_unit(points: np.ndarray) -> None:
    assert points.shape == (NUM_POINTS, 3) and points.dtype == np.float32
    assert np.isfinite(points).all()
    lo, hi = points.min(axis=0), points.max(axis=0)
    assert np.abs((lo + hi) / 2).max() < 0.02, "centred on its bounding box"
    assert 0.95 < np.linalg.norm(hi - lo) <= 1.0 + 1e-5, "bounding-box diagonal 1"
    assert np.abs(points).max() <= 0.5 + 1e-5


def test_scene_clouds_are_unit(scenes: list[Scene]) -> None:
    for scene in scenes:
        for k in range(scene.num_objects):
            _check_unit(scene.points[k])
        assert (scene.scales > 0).all() and np.isfinite(scene.centres).all()


def test_variant_clouds_are_unit_across_families() -> None:
    rng = np.random.default_rng(0)
    for category in CATEGORIES[::3]:
        variant = f"{category.name}/{int(rng.integers(0, VARIANTS_PER_CATEGORY)):02d}"
        _check_unit(sample_variant(variant, refine=False))
        assert abs(variant_shape(variant).scale - np.linalg.norm(variant_shape(variant).extents)) < 1e-4


def test_sampling_is_uniform_by_area() -> None:
    mesh = trimesh.creation.box(extents=(4.0, 1.0, 1.0))  # side faces 4 m2 each, end faces 1 m2
    pts = sample_surface(mesh, 20000, np.random.default_rng(1))
    on_ends = np.isclose(np.abs(pts[:, 0]), 2.0).mean()
    assert abs(on_ends - 2 / 18) < 0.01


def test_variants_differ_within_a_category() -> None:
    clouds = [variant_shape(f"Faucet/{k:02d}").extents for k in range(VARIANTS_PER_CATEGORY)]
    assert len({tuple(np.round(c, 4)) for c in clouds}) == VARIANTS_PER_CATEGORY
