"""Layout: furniture never overlaps, everything rests on something, controls follow room logic."""

from __future__ import annotations

import numpy as np
import pytest

from services.env.benchmark.compose import compose
from services.env.benchmark.controls import stove_model
from services.env.benchmark.layout import Item, Layout
from services.env.benchmark.scene import ROOM_TYPES

TOL = 1e-3


def _layouts() -> list[Layout]:
    return [compose(rt, split, i, 0)[0] for rt in ROOM_TYPES for split in ("train", "ood") for i in range(8)]


@pytest.fixture(scope="module")
def layouts() -> list[Layout]:
    return _layouts()


def _box(it: Item) -> tuple[np.ndarray, np.ndarray]:
    return it.centre - it.ext / 2, it.centre + it.ext / 2


def test_furniture_never_overlaps_and_stands_in_the_room(layouts: list[Layout]) -> None:
    for lay in layouts:
        floor = [it for it in lay.items if it.mount == "floor"]
        for it in floor:
            assert abs(it.bottom) < TOL
            r = it.footprint()
            assert r.x0 >= -TOL and r.y0 >= -TOL and r.x1 <= lay.room.width + TOL and r.y1 <= lay.room.depth + TOL
        for a in range(len(floor)):
            for b in range(a + 1, len(floor)):
                assert not floor[a].footprint().overlaps(floor[b].footprint(), -TOL), (
                    floor[a].category,
                    floor[b].category,
                )


def test_objects_rest_on_something(layouts: list[Layout]) -> None:
    for lay in layouts:
        for it in lay.items:
            if it.mount == "surface":
                sup = lay.items[it.support]
                levels = sup.bottom + np.asarray(sup.geom.levels) * sup.jitter
                assert np.min(np.abs(levels - it.bottom)) < TOL, (it.category, sup.category)
                f, s = it.footprint(), sup.footprint()
                assert f.x0 >= s.x0 - TOL and f.x1 <= s.x1 + TOL and f.y0 >= s.y0 - TOL and f.y1 <= s.y1 + TOL
            elif it.mount == "part":  # knobs, burners, sinks, faucets touch what they belong to
                (lo, hi), (slo, shi) = _box(it), _box(lay.items[it.support])
                assert (lo <= shi + 0.01).all() and (hi >= slo - 0.01).all(), it.category
            elif it.mount == "wall":
                lo, hi = _box(it)
                gaps = [lo[1], lay.room.width - hi[0], lay.room.depth - hi[1], lo[0]]
                # blinds and curtains hang in front of their window
                limit = 0.2 if it.category in ("Blinds", "Curtains") else 0.01
                assert min(gaps) < limit and min(gaps) > -0.01, it.category
                assert lo[2] > -TOL and hi[2] <= lay.room.height + TOL
            elif it.mount == "ceiling":
                assert abs(it.top - lay.room.height) < TOL
            elif it.mount == "cover":
                assert abs(it.bottom) < TOL


def test_switch_panel_binding_follows_room_logic(layouts: list[Layout]) -> None:
    checked = 0
    for lay in layouts:
        for t, r in lay.bindings:
            trig, resp = lay.items[t], lay.items[r]
            assert trig.variant.split("/")[0] != resp.variant.split("/")[0]  # never a copy of the target
            if trig.category == "LightSwitch":
                assert np.linalg.norm(trig.centre - resp.centre) > 0.3  # on a wall, not stuck to the lamp
                checked += 1
            if trig.category == "LightSwitch" and resp.category == "CeilingLamp":
                door = next(it for it in lay.items if it.category == "Door")
                assert trig.wall == door.wall and abs(lay.wall_t(trig) - lay.wall_t(door)) < 1.2
    assert checked > 20


def test_stove_models_fix_different_permutations() -> None:
    models = [stove_model(f"Stove/{k:02d}") for k in range(16)]
    with_knobs = [m for m in models if m[0]]
    assert with_knobs and len(with_knobs) < len(models)  # some glass hobs, some knob stoves
    assert len({perm for _, perm in with_knobs}) > 1
    assert any(perm != tuple(range(n)) for n, perm in with_knobs)
    assert stove_model("Stove/03") == stove_model("Stove/03")


def test_every_tv_has_a_remote(layouts: list[Layout]) -> None:
    for lay in layouts:
        tvs = [i for i, it in enumerate(lay.items) if it.category == "Television"]
        bound = {r for t, r in lay.bindings if lay.items[t].category == "RemoteControl"}
        assert set(tvs) == bound
