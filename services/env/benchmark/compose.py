"""Compose one room from its spec: draw the category counts, then place shell, furniture, wall
items, ceiling items, sinks, surface objects and finally the controls, in that order.

Deterministic from (room_type, split, index, seed): the only randomness is one numpy Generator
seeded from a stable hash of those four values.
"""

from __future__ import annotations

import numpy as np

from services.env.benchmark import containment, controls
from services.env.benchmark.categories import by_name
from services.env.benchmark.grammar import GRAMMAR, responder_categories, trigger_categories
from services.env.benchmark.layout import Item, Layout, keep_out
from services.env.benchmark.placement import Room
from services.env.benchmark.pointcloud import stable_seed
from services.env.benchmark.rooms import OOD_BOOSTS, OOD_CATEGORIES, OOD_ONLY_POOL, OOD_SCALE, ROOMS, Pool

# wall items that hang by a piece of furniture: category -> furniture it goes with
ANCHORS = {
    "RangeHood": ("Stove",),
    "WallCabinet": ("CounterTop",),
    "Mirror": ("Vanity", "Dresser"),
    "Television": ("TVStand", "Dresser"),
    "ShowerHead": ("Bathtub",),
    "ToiletPaperHanger": ("Toilet",),
    "HandTowelHolder": ("Vanity",),
    "TowelHolder": ("Bathtub",),
    "ShowerCurtain": ("Bathtub",),
    "Painting": ("Sofa", "Bed"),
}
ABOVE = ("RangeHood", "Mirror", "Television", "WallCabinet", "Painting", "ShowerHead", "ShowerCurtain")
FOLLOWERS = ("Microwave", "Toaster")  # placed last, by the food already on the counter if there is room
_FOOD = ("Microwave", "Toaster", "Bread", "Potato", "Egg", "Tomato", "Apple", "Knife", "ButterKnife", "CuttingBoard")
CLUSTERS = {
    **dict.fromkeys(_FOOD, "food"),
    **dict.fromkeys(("Pen", "Pencil", "Book", "Newspaper", "Notebook"), "paper"),
    **dict.fromkeys(("Mug", "CoffeeMachine"), "coffee"),
    "ToiletPaper": "ToiletPaperHanger",
    "Towel": "TowelHolder",
    "HandTowel": "HandTowelHolder",
    **dict.fromkeys(("SprayBottle", "Cloth"), "wash"),
}
CLUSTER_P = 0.8
RELATED = trigger_categories() | responder_categories()
MANY = {c for row in GRAMMAR if row.kind == "many_to_many" for c in (row.trigger, row.responder)} - {
    "Floor",
    "Fridge",
}
COVERS = ("Rug", "BathMat", "DogBed")
WINDOW_COVERS = ("Blinds", "Curtains")
# categories that always bring a relation: a self row, a ceiling lamp (always switched), a TV (its remote)
SURE_RELATION = {row.trigger for row in GRAMMAR if row.is_self} | {"CeilingLamp", "Television"}
SINK_SUPPORTS = {"kitchen": ("CounterTop", "KitchenIsland"), "bathroom": ("Vanity",)}


def draw_counts(
    pool: tuple[Pool, ...],
    rng: np.random.Generator,
    allowed: frozenset[str] | None = None,
    boosts: dict[str, tuple[float, int]] | None = None,
) -> list[str]:
    """Category names of one room. `boosts` (OOD style) add presence probability and extra counts
    to small background things, floor background and many-to-many categories; a room keeps one
    bed or stove however full it is, and one-to-one relations stay as sparse."""
    boosts = boosts or {}
    names: list[str] = []
    for entry in pool:
        if allowed is not None and entry.category not in allowed:
            continue
        if entry.category not in RELATED and not (entry.hi == 1 and entry.p >= 0.9):
            kind = "small" if by_name()[entry.category].mount in ("surface", "wall") else "floor"
        else:
            kind = "related" if entry.category in MANY else "none"
        more = boosts.get(kind, (0.0, 0))
        if rng.random() < entry.p + more[0]:
            names += [entry.category] * int(rng.integers(entry.lo, entry.hi + 1 + more[1]))
    return names


def compose(room_type: str, split: str, index: int, seed: int) -> tuple[Layout, Item]:
    """Lay out the scene; returns the layout and its door (the anchor of the switch panel)."""
    rng = np.random.default_rng(stable_seed("scene", room_type, split, index, seed))
    spec = ROOMS[room_type]  # type: ignore[index]
    ood = split == "ood"
    names = draw_counts(spec.pool, rng, OOD_CATEGORIES, OOD_BOOSTS) if ood else draw_counts(spec.pool, rng)
    if ood:
        names += draw_counts(OOD_ONLY_POOL, rng, None)
    if not any(n in SURE_RELATION for n in names):  # every real room has at least a switched light
        names.append("CeilingLamp")
    lay = Layout(rng, Room(1.0, 1.0, 1.0), ood, split)
    lay.switch_z, lay.outlet_high = float(rng.uniform(0.9, 1.35)), spec.outlet_high  # the building's style
    door = _shell(lay, room_type, ood)
    cats = by_name()
    # big furniture first; floor covers last so they never crowd out furniture
    floor = sorted((n for n in names if cats[n].mount == "floor"), key=lambda n: (n in COVERS, -_area(n)))
    for name in floor:
        if name in COVERS:  # rugs and mats lie under furniture: they take no floor space
            lay.place_cover(name)
            continue
        centre = True if ood and rng.random() < 0.3 else None  # OOD style: furniture off the walls
        i = lay.place_floor(name, centre_mode=centre)
        if i is not None and name == "Stove":
            controls.add_stove_parts(lay, i)
    for name in (n for n in names if cats[n].mount == "wall" and n not in WINDOW_COVERS):
        _place_anchored(lay, name)
    _cover_windows(lay, [n for n in names if n in WINDOW_COVERS])
    for name in (n for n in names if cats[n].mount == "ceiling"):
        lay.place_ceiling(name, avoid=0.9 if name != "SmokeDetector" else 0.3)
    for _ in range(names.count("Sink")):
        controls.add_sink(lay, SINK_SUPPORTS.get(room_type, ("CounterTop", "Vanity")))
    anchors: dict[str, np.ndarray] = {}
    surface = [n for n in names if cats[n].mount == "surface"]
    held = []
    for name in sorted(surface, key=lambda n: n in FOLLOWERS):
        if containment.want_held(lay, name):
            held.append(name)
        else:
            _place_clustered(lay, name, anchors)
    for name in containment.held_order(held):  # in the fridge, on a burner, on its towel bar...
        if containment.place_held(lay, name) is None:
            _place_clustered(lay, name, anchors)
    controls.add_switches(lay, door, spec)
    controls.add_remotes_and_mice(lay, spec.mouse_p)
    controls.add_wall_controls(lay, door)
    return lay, door


def _place_clustered(lay: Layout, name: str, anchors: dict[str, np.ndarray]) -> None:
    """Things used together lie together (food by the knives, pens by the books), often not always."""
    group = CLUSTERS.get(name)
    near = anchors.get(group) if group and lay.rng.random() < CLUSTER_P else None
    if group in by_name() and near is None and lay.rng.random() < CLUSTER_P:  # by its holder on the wall
        near = next((it.centre for it in lay.items if it.category == group), None)
    i = lay.place_on(name, by_name()[name].on, near=near)
    if i is not None and group and group not in anchors:
        anchors[group] = lay.items[i].centre


def _area(name: str) -> float:
    (w0, w1), (d0, d1), _ = by_name()[name].size
    return (w0 + w1) * (d0 + d1) / 4


def _shell(lay: Layout, room_type: str, ood: bool) -> Item:
    """Floor (its variant sets the room's proportions), door with clearance, windows."""
    spec = ROOMS[room_type]  # type: ignore[index]
    rng = lay.rng
    area = float(rng.uniform(*spec.area)) * (OOD_SCALE["area"] if ood else 1.0)
    height = float(rng.uniform(*spec.height)) * (OOD_SCALE["height"] if ood else 1.0)
    floor = lay.make("Floor", "shell")
    fw, fd, _ = floor.geom.extents.astype(np.float64)
    floor.jitter = float(np.sqrt(area / (fw * fd)))  # isotropic: the variant's proportions stay
    lay.room = Room(float(fw * floor.jitter), float(fd * floor.jitter), height)
    # the floor mesh's origin is the top of its slab: put it at z = 0
    floor.centre = np.array([lay.room.width / 2, lay.room.depth / 2, float(floor.geom.offset[2]) * floor.jitter])
    lay.add(floor)
    door_i = None
    while door_i is None:
        door_i = lay.place_wall("Door", wall=int(rng.integers(0, 4)), z=1.05)
    door = lay.items[door_i]
    door.centre[2] = door.ext[2] / 2  # doors stand on the floor
    keep_out(lay.room, door.wall, lay.wall_t(door), float(door.size[0]), 1.0)
    for _ in range(int(rng.integers(spec.windows[0], spec.windows[1] + 1))):
        lay.place_wall("Window", z=float(rng.uniform(1.35, 1.55)))
    return door


def _place_anchored(lay: Layout, name: str) -> None:
    """By its furniture (a hood over the stove, a holder by the toilet), else anywhere on a wall.
    A second towel bar joins the first: towel bars come in racks."""
    same = [it for it in lay.items if it.category == name and name == "TowelHolder"]
    anchors = same or [it for it in lay.items if it.category in ANCHORS.get(name, ()) and it.wall >= 0]
    if anchors and lay.rng.random() < 0.85:
        a = anchors[int(lay.rng.integers(0, len(anchors)))]
        t = lay.wall_t(a)
        if name in ("ToiletPaperHanger", "HandTowelHolder", "TowelHolder"):
            t += float(lay.rng.uniform(0.3, 0.6)) * (1 if lay.rng.random() < 0.5 else -1)
        above = a.top + 0.1 if name in ABOVE else None
        if lay.place_wall(name, wall=a.wall, t=t, min_bottom=above) is not None:
            return
    lay.place_wall(name)


def _cover_windows(lay: Layout, covers: list[str]) -> None:
    windows = [it for it in lay.items if it.category == "Window"]
    for window, name in zip(windows, covers, strict=False):
        n0 = float(window.size[1]) + 0.01
        lay.place_wall(
            name, wall=window.wall, t=lay.wall_t(window), z=float(window.centre[2]) + 0.05, n0=n0, check=False
        )
