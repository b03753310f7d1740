"""What holds what: food in the fridge or microwave or a pan, pans on burners, dishes in a sink,
towels and rolls on their holders. Each placement records a contact (holder, held) in the layout;
the grammar's contact rows hold exactly for those pairs (the microwave heats what is inside it).

Held objects get mount "held" and `support` = the object that holds them (for a dish in a sink,
the faucet above the sink, the thing that fills it, is the contact). Never a relation without a
contact: this module only places; relations.py turns contacts into relations.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from services.env.benchmark.layout import Item, Layout
from services.env.benchmark.placement import Rect, rect_at

FOODS = ("Bread", "Potato", "Egg", "Tomato", "Apple")
# holder category -> (what it may hold, interior floors as fractions of its height, share held there)
CONTAINERS: dict[str, tuple[tuple[str, ...], tuple[float, ...], float]] = {
    "Fridge": (FOODS, (0.1, 0.4, 0.7), 0.35),
    "Microwave": (FOODS, (0.12,), 0.12),
    "Pan": (("Egg", "Potato"), (0.25,), 0.35),
    "Pot": (("Egg", "Potato"), (0.2,), 0.35),
}
OPEN_TOP = ("Pan", "Pot")  # what lies in a pan may stand above its rim
IN_SINK = (("Pot", 0.3), ("Bowl", 0.25), ("Cup", 0.2), ("Mug", 0.2))
ON_HOLDER = {
    "Towel": ("TowelHolder", 0.55),
    "HandTowel": ("HandTowelHolder", 0.8),
    "ToiletPaper": ("ToiletPaperHanger", 0.55),
}
ON_BURNER = 0.6  # share of pans and pots standing on a free burner of the stove


def held_order(names: list[str]) -> list[str]:
    """Holders first (pans onto burners before food goes into them)."""
    return sorted(names, key=lambda n: (n not in CONTAINERS, n))


# share of instances that go into/onto a holder when the room has one
WANT_HELD = {
    **dict.fromkeys(FOODS, 0.6),
    "Pan": 0.7,
    "Pot": 0.7,
    "Bowl": 0.15,
    "Cup": 0.15,
    "Mug": 0.2,
    **{name: p for name, (_, p) in ON_HOLDER.items()},
}


def want_held(lay: Layout, name: str) -> bool:
    """Whether this instance goes into/onto a holder, if the room has one (drawn once per instance)."""
    return name in WANT_HELD and lay.rng.random() < WANT_HELD[name]


def place_held(lay: Layout, name: str) -> int | None:
    """Into a container, onto a holder or burner, or into a sink; None when nothing can hold it."""
    if name in ON_HOLDER:
        return _hang(lay, name, ON_HOLDER[name][0])
    if name in ("Pan", "Pot") and lay.rng.random() < ON_BURNER / (ON_BURNER + dict(IN_SINK).get(name, 0.0)):
        i = _on_burner(lay, name)
        if i is not None:
            return i
    if name in dict(IN_SINK):
        i = _in_sink(lay, name)
        if i is not None or name not in FOODS:
            return i
    holders = [k for k, (held, _, _) in CONTAINERS.items() if name in held]
    found = [i for i, it in enumerate(lay.items) if it.category in holders]
    for c in lay.rng.permutation(found) if found else []:
        i = _inside(lay, name, int(c))
        if i is not None:
            return i
    return None


def _held_item(lay: Layout, name: str) -> Item:
    item = lay.make(name, "held")
    item.turns, item.yaw = int(lay.rng.integers(0, 4)), float(lay.rng.uniform(0, np.pi / 2))
    return item


def _commit(lay: Layout, item: Item, holder: int, contact: int) -> int:
    item.support = holder
    i = lay.add(item)
    lay.contacts.append((contact, i))
    return i


def _inside(lay: Layout, name: str, c: int) -> int | None:
    box = lay.items[c]
    _, floors, _ = CONTAINERS[box.category]
    item = _held_item(lay, name)
    e, inner = item.ext, box.ext * np.array([0.8, 0.8, 1.0])
    for _ in range(8):
        level = int(lay.rng.integers(0, len(floors)))
        top = floors[level + 1] if level + 1 < len(floors) else 0.9 if box.category not in OPEN_TOP else 9.0
        if e[0] > inner[0] or e[1] > inner[1] or e[2] > (top - floors[level]) * inner[2]:
            return None
        x, y = (box.centre[:2] + lay.rng.uniform(-0.5, 0.5, 2) * (inner[:2] - e[:2])).tolist()
        rect = rect_at(x, y, float(e[0]), float(e[1]))
        area = rect_at(float(box.centre[0]), float(box.centre[1]), float(inner[0]), float(inner[1]))
        if lay.room.surface_free((c, 100 + level), rect, area):
            lay.room.take_surface((c, 100 + level), rect)
            item.centre = np.array([x, y, box.bottom + floors[level] * box.ext[2] + e[2] / 2])
            return _commit(lay, item, c, c)
    return None


def _on_burner(lay: Layout, name: str) -> int | None:
    taken = {lay.items[h].support for h in range(len(lay.items)) if lay.items[h].mount == "held"}
    burners = [i for i, it in enumerate(lay.items) if it.category == "StoveBurner" and i not in taken]
    if not burners:
        return None
    b = int(burners[int(lay.rng.integers(0, len(burners)))])
    item = _held_item(lay, name)
    burner = lay.items[b]
    item.centre = np.array([burner.centre[0], burner.centre[1], burner.top + item.ext[2] / 2])
    return _commit(lay, item, b, b)


def _in_sink(lay: Layout, name: str) -> int | None:
    """In a sink's basin; the contact is the sink's faucet (what fills it)."""
    faucets = [(i, it.support) for i, it in enumerate(lay.items) if it.category == "Faucet" and it.support >= 0]
    if not faucets:
        return None
    f, s = faucets[int(lay.rng.integers(0, len(faucets)))]
    sink, item = lay.items[s], _held_item(lay, name)
    e = item.ext
    if e[0] > sink.ext[0] * 0.9 or e[1] > sink.ext[1] * 0.9:
        return None
    rect = rect_at(float(sink.centre[0]), float(sink.centre[1]), float(e[0]), float(e[1]))
    if not lay.room.surface_free((s, 100), rect, Rect(-1e9, -1e9, 1e9, 1e9)):
        return None
    lay.room.take_surface((s, 100), rect)
    item.centre = np.array([rect.x0 + e[0] / 2, rect.y0 + e[1] / 2, sink.bottom + 0.01 + e[2] / 2])
    return _commit(lay, item, s, f)


def _hang(lay: Layout, name: str, holder: str) -> int | None:
    """On a holder with room: a roll on its hanger, one or two towels over a bar."""
    load = Counter(t for t, _ in lay.contacts)
    room_for = 2 if holder == "TowelHolder" else 1  # a towel bar takes two towels
    free = [i for i, it in enumerate(lay.items) if it.category == holder and load[i] < room_for]
    if not free:
        return None
    h = int(free[int(lay.rng.integers(0, len(free)))])
    bar, item = lay.items[h], lay.make(name, "held")
    item.turns = bar.turns
    x, y = lay.room.wall_point(bar.wall, lay.wall_t(bar), float(item.size[1]) / 2 + 0.005)  # back on the wall
    item.centre = np.array([x, y, bar.centre[2] - item.ext[2] / 2 + 0.02])
    return _commit(lay, item, h, h)
