"""Held-out and per-instance geometry: test-only variants never reach training, every object has its
own cloud, size and angle, held objects lie in what holds them, and every scene has a relation."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from services.env.benchmark.categories import variant_seen_in_training
from services.env.benchmark.compose import compose
from services.env.benchmark.leaks import identical_clouds
from services.env.benchmark.pointcloud import instance_points, turned_box
from services.env.benchmark.scene import ROOM_TYPES, Scene
from services.env.benchmark.stats import layout_figures


def test_no_test_only_variant_occurs_in_a_train_scene() -> None:
    for rt in ROOM_TYPES:
        for i in range(12):
            lay, _ = compose(rt, "train", i, 0)
            assert all(variant_seen_in_training(it.variant) for it in lay.items), (rt, i)


def test_test_scenes_mix_seen_and_unseen_variants() -> None:
    flags = [
        variant_seen_in_training(it.variant)
        for rt in ROOM_TYPES
        for i in range(6)
        for it in compose(rt, "test", i, 0)[0].items
    ]
    assert 0.3 <= 1 - float(np.mean(flags)) <= 0.5


def test_two_instances_of_one_variant_have_different_clouds(scenes: list[Scene]) -> None:
    pairs = 0
    for scene in scenes:
        by_variant: dict[str, list[int]] = {}
        for o in scene.objects:
            by_variant.setdefault(o.variant, []).append(o.id)
        for ids in (v for v in by_variant.values() if len(v) > 1):
            a, b = scene.points[ids[0]], scene.points[ids[1]]
            assert not np.array_equal(a, b)
            pairs += 1
    assert pairs > 0
    same, total = identical_clouds(scenes)
    assert same == 0 and total == sum(s.num_objects for s in scenes)


def test_clouds_are_unit_boxes_in_room_axes(scenes: list[Scene]) -> None:
    for scene in scenes:
        lo, hi = scene.points.min(axis=1), scene.points.max(axis=1)
        assert np.allclose(np.linalg.norm(hi - lo, axis=1), 1.0, atol=0.05)
        world_lo = lo * scene.scales[:, None] + scene.centres
        world_hi = hi * scene.scales[:, None] + scene.centres
        box_lo, box_hi = scene.centres - scene.extents / 2, scene.centres + scene.extents / 2
        assert (world_lo >= box_lo - 0.01).all() and (world_hi <= box_hi + 0.01).all()


def test_free_objects_stand_at_any_angle_and_vary_in_size() -> None:
    lay, _ = compose("kitchen", "train", 0, 0)
    surface = [it for it in lay.items if it.mount in ("surface", "held")]
    assert len({round(it.angle % (np.pi / 2), 3) for it in surface}) > len(surface) // 2
    jitter = Counter(round(it.jitter, 4) for it in lay.items if it.mount in ("floor", "wall"))
    assert len(jitter) > 5  # furniture and wall items are no longer their variant's exact size
    offset, ext = turned_box("Knife/02", np.pi / 4)
    pts = instance_points("Knife/02", np.pi / 4, 7)
    assert np.allclose(pts.max(axis=0) - pts.min(axis=0), ext / np.linalg.norm(ext), atol=0.03)
    assert not np.array_equal(pts, instance_points("Knife/02", np.pi / 4, 8))
    assert np.array_equal(pts, instance_points("Knife/02", np.pi / 4, 7))


@pytest.mark.parametrize("room_type", ["kitchen", "bathroom"])  # fridges, pans, sinks, towel bars
def test_held_objects_lie_in_or_on_what_holds_them(room_type: str) -> None:
    held = 0
    for i in range(6):
        lay, _ = compose(room_type, "test", i, 0)
        for it in lay.items:
            if it.mount != "held":
                continue
            holder = lay.items[it.support]
            lo, hi = holder.centre - holder.ext / 2 - 0.05, holder.centre + holder.ext / 2 + 0.05
            assert (it.centre[:2] >= lo[:2]).all() and (it.centre[:2] <= hi[:2]).all(), (it.category, holder.category)
            held += 1
    assert held > 0


def test_every_scene_has_a_relation() -> None:
    for rt in ROOM_TYPES:
        for split in ("train", "test", "ood"):
            for i in range(8):
                assert layout_figures(rt, split, i).relations, (rt, split, i)


def test_switches_and_outlets_overlap_in_height() -> None:
    z: dict[str, list[float]] = {"LightSwitch": [], "Outlet": []}
    for rt in ROOM_TYPES:
        for i in range(10):
            for it in compose(rt, "train", i, 0)[0].items:
                if it.category in z:
                    z[it.category].append(float(it.centre[2]))
    assert max(z["Outlet"]) > min(z["LightSwitch"])  # height alone does not tell them apart
    assert np.std(z["LightSwitch"]) > 0.08  # switch height varies by building
