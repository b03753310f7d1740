"""Controls and their one-to-one binding, by room logic rather than by file order.

The switch panel by the door drives the ceiling lamps and a few other lights and fans in an order
that only interaction reveals; other switches sit by what they drive (a floor lamp, a window's
blinds). Stove knobs drive burners through a permutation fixed per stove model. Every TV gets a
remote somewhere in the room. Controls are never placed on or copied from their targets.
"""

from __future__ import annotations

import numpy as np

from services.env.benchmark.layout import Item, Layout
from services.env.benchmark.pointcloud import stable_seed
from services.env.benchmark.rooms import RoomSpec

KNOB_STOVE_SHARE = 0.35  # the other stove models are glass hobs with no separate knobs or burners
REMOTE_SUPPORTS = (
    "CoffeeTable",
    "SideTable",
    "Nightstand",
    "TVStand",
    "Sofa",
    "ArmChair",
    "Bed",
    "Desk",
    "Dresser",
)


def stove_model(variant: str) -> tuple[int, tuple[int, ...]]:
    """(number of burners, knob k -> burner permutation) of a stove model; (0, ()) for glass hobs."""
    rng = np.random.default_rng(stable_seed("stove-model", variant))
    if rng.random() >= KNOB_STOVE_SHARE:
        return 0, ()
    n = int(rng.choice([2, 3, 4, 4, 4, 6]))
    return n, tuple(int(k) for k in rng.permutation(n))


def add_stove_parts(lay: Layout, s: int) -> None:
    stove = lay.items[s]
    n, perm = stove_model(stove.variant)
    if n == 0:
        return
    w, d, h = stove.size
    cooktop = float(stove.geom.levels[0]) * stove.jitter if len(stove.geom.levels) else h
    rows = 2 if n >= 4 else 1
    cols = int(np.ceil(n / rows))
    burner_variant, knob_variant = lay.pick_variant("StoveBurner"), lay.pick_variant("StoveKnob")
    burners = []
    for k in range(n):
        r, c = divmod(k, cols)
        b = lay.make("StoveBurner", "part", burner_variant, turns=stove.turns)
        bh = float(b.size[2])
        x = (c + 0.5) / cols * w * 0.8 - w * 0.4
        y = 0.0 if rows == 1 else (r - 0.5) * d * 0.45
        b.centre = stove.local_to_room(np.array([x, y, -h / 2 + cooktop + bh / 2]))
        b.support = s
        burners.append(lay.add(b))
        lay.room.take_surface((s, 0), b.footprint())
    for k in range(n):
        knob = lay.make("StoveKnob", "part", knob_variant, turns=stove.turns)
        kd = float(knob.size[1])
        x = (k + 0.5) / n * w * 0.8 - w * 0.4
        knob.centre = stove.local_to_room(np.array([x, d / 2 - 0.05 + kd / 2, -h / 2 + cooktop - 0.07]))
        knob.support = s
        lay.bindings.append((lay.add(knob), burners[perm[k]]))


def add_sink(lay: Layout, support_names: tuple[str, ...]) -> None:
    """A sink on a counter or vanity (turned like it), and a faucet on the sink's rear rim."""
    candidates = lay.supports(support_names)
    if not candidates:
        return
    sink = lay.make("Sink", "part")
    for _ in range(12):  # a second sink goes beside the first when the counter is wide enough
        s = candidates[int(lay.rng.integers(0, len(candidates)))]
        counter = lay.items[s]
        sink.turns = counter.turns
        sw, sd, sh = sink.size
        cw, cd, chh = counter.size
        if sw > cw - 0.04:
            continue
        x = float(lay.rng.uniform(-(cw - sw) / 2 + 0.02, (cw - sw) / 2 - 0.02))
        sink.centre = counter.local_to_room(np.array([x, 0.03, chh / 2 + sh / 2]))
        if lay.room.surface_free((s, 0), sink.footprint(), counter.footprint()):
            break
    else:
        return
    sink.support = s
    i = lay.add(sink)
    lay.room.take_surface((s, 0), sink.footprint())
    faucet = lay.make("Faucet", "part", turns=counter.turns)
    fw, fd, fh = faucet.size
    faucet.centre = counter.local_to_room(np.array([x, 0.03 - sd / 2 + fd / 2 - 0.02, chh / 2 + sh + fh / 2]))
    faucet.support = i
    lay.add(faucet)


def nearest_wall(lay: Layout, item: Item) -> tuple[int, float]:
    """(wall, position along it) closest to a floor item."""
    if item.wall >= 0:
        return item.wall, lay.wall_t(item)
    x, y = float(item.centre[0]), float(item.centre[1])
    dists = [y, lay.room.width - x, lay.room.depth - y, x]
    wall = int(np.argmin(dists))
    return wall, [x, y, lay.room.width - x, lay.room.depth - y][wall]


def add_switches(lay: Layout, door: Item, spec: RoomSpec) -> None:
    cats = [it.category for it in lay.items]
    lamps = [i for i, c in enumerate(cats) if c == "CeilingLamp"]
    others = [i for i, c in enumerate(cats) if c in spec.switch_p and lay.rng.random() < spec.switch_p[c]]
    by_target = [i for i in others if cats[i] in ("FloorLamp", "Blinds")]
    in_panel = lamps + [i for i in others if i not in by_target]
    panel, overflow = in_panel[: spec.panel_max], in_panel[spec.panel_max :]
    order = lay.rng.permutation(len(panel))  # which rocker drives which light is not visible
    first = 1 if lay.rng.random() < 0.5 else -1
    door_w = float(door.size[0])
    gap = float(lay.rng.uniform(0.12, 0.3))
    z = lay.switch_z + float(lay.rng.normal(0.0, 0.02))
    variant = lay.pick_variant("LightSwitch")
    for slot, k in enumerate(order):
        for side in (first, -first):  # beside the door frame, on the other side if this one is taken
            t = lay.wall_t(door) + side * (door_w / 2 + gap + slot * 0.1)
            sw = lay.place_wall("LightSwitch", wall=door.wall, t=t, z=z, variant=variant, fallback=False, spread=0.3)
            if sw is not None:
                lay.bindings.append((sw, panel[int(k)]))
                break
        else:
            overflow.append(panel[int(k)])
    for target in overflow + by_target:
        wall, t = nearest_wall(lay, lay.items[target])
        offset = float(lay.rng.uniform(0.4, 1.2)) * (1 if lay.rng.random() < 0.5 else -1)
        sw = lay.place_wall("LightSwitch", wall=wall, t=t + offset, z=lay.switch_z + float(lay.rng.normal(0.0, 0.02)))
        if sw is not None:
            lay.bindings.append((sw, target))


def add_remotes_and_mice(lay: Layout, mouse_p: float) -> None:
    for i, it in enumerate(list(lay.items)):
        if it.category == "Television":
            remote = lay.place_on("RemoteControl", REMOTE_SUPPORTS)
            if remote is not None:
                lay.bindings.append((remote, i))
        elif it.category == "Laptop" and it.support >= 0 and lay.rng.random() < mouse_p:
            side = 1 if lay.rng.random() < 0.5 else -1
            near = it.centre + np.array([side * 0.3, 0.0, 0.0])
            mouse = lay.place_on("Mouse", (lay.items[it.support].category,), near=near)
            if mouse is not None:
                lay.bindings.append((mouse, i))


def add_wall_controls(lay: Layout, door: Item) -> None:
    """Thermostats for air conditioners (often by the door) and handles below shower heads."""
    for i, it in enumerate(list(lay.items)):
        if it.category == "AirConditioner":
            by_door = lay.rng.random() < 0.5
            wall = door.wall if by_door else None
            t = lay.wall_t(door) + float(lay.rng.uniform(0.7, 1.4)) * (1 if lay.rng.random() < 0.5 else -1)
            thermo = lay.place_wall("Thermostat", wall=wall, t=t if by_door else None)
            if thermo is not None:
                lay.bindings.append((thermo, i))
        elif it.category == "ShowerHead":
            t = lay.wall_t(it) + float(lay.rng.uniform(-0.3, 0.3))
            handle = lay.place_wall(
                "ShowerHandle", wall=it.wall, t=t, z=float(it.centre[2]) - float(lay.rng.uniform(0.7, 0.9))
            )
            if handle is not None:
                lay.bindings.append((handle, i))
