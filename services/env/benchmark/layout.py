"""Lay out one room: shell, floor furniture without overlap, wall items, objects on surfaces.

An Item's box is placed directly (centre and axis-aligned extents in the room frame): the point
cloud is normalised by the same box, so the geometry and the layout can never disagree. Controls
and their one-to-one binding are added by controls.py; this module places, it does not relate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.env.benchmark.categories import (
    IN_DISTRIBUTION_VARIANTS,
    TRAIN_VARIANTS,
    VARIANTS_PER_CATEGORY,
    by_name,
    size_jitter_range,
)
from services.env.benchmark.placement import GAP, Rect, Room, rect_at, turned
from services.env.benchmark.pointcloud import VariantShape, turned_box, variant_shape

TRIES = 40
UNSEEN_IN_TEST = 0.4  # probability that a test object draws a variant never seen in training

# centre heights (m) of wall items; None = a category placed by a dedicated rule
WALL_Z: dict[str, tuple[float, float]] = {
    "LightSwitch": (1.05, 1.25),
    "Outlet": (0.2, 0.5),
    "Thermostat": (1.4, 1.6),
    "Painting": (1.4, 1.7),
    "Poster": (1.4, 1.7),
    "Mirror": (1.45, 1.65),
    "Calendar": (1.4, 1.6),
    "Clock": (1.7, 2.0),
    "WallCabinet": (1.8, 1.9),
    "WallShelf": (1.3, 1.7),
    "WallLamp": (1.7, 1.9),
    "AirConditioner": (2.05, 2.15),
    "ToiletPaperHanger": (0.6, 0.95),  # the three holders overlap in height, as in real bathrooms
    "HandTowelHolder": (0.8, 1.15),
    "TowelHolder": (0.75, 1.2),
    "ShowerHead": (1.85, 2.0),
    "ShowerHandle": (1.0, 1.2),
    "Television": (1.1, 1.4),
    "ShowerCurtain": (1.2, 1.3),
    "RangeHood": (1.75, 1.85),
}
# floor things that stand at any angle when they stand in the room (not against a wall)
FREE_FLOOR = {
    "Chair",
    "Stool",
    "BasketBall",
    "Ottoman",
    "Dumbbell",
    "BaseballBat",
    "TennisRacket",
    "DogBed",
    "ArtStand",
}
CENTRE_FLOOR = {
    "DiningTable",
    "CoffeeTable",
    "KitchenIsland",
    "Rug",
    "Ottoman",
    "BathMat",
    "Chair",
    "Stool",
    "BasketBall",
    "DogBed",
    "Dumbbell",
    "BaseballBat",
    "TennisRacket",
    "ArtStand",
    "BathScale",
}


@dataclass
class Item:
    category: str
    variant: str
    geom: VariantShape
    turns: int  # quarter turns about z from the canonical frame
    jitter: float  # isotropic size factor of this instance
    mount: str
    support: int = -1
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wall: int = -1  # the wall a wall item hangs on / a floor item stands against
    yaw: float = 0.0  # radians on top of the quarter turns, for objects free to stand at any angle

    @property
    def angle(self) -> float:
        return self.turns * np.pi / 2 + self.yaw

    @property
    def size(self) -> np.ndarray:
        """Canonical-frame (unturned) box size of this instance, metres."""
        return self.geom.extents.astype(np.float64) * self.jitter

    @property
    def ext(self) -> np.ndarray:
        if self.yaw == 0.0:
            return turned(self.geom.extents.astype(np.float64), self.turns) * self.jitter
        return turned_box(self.variant, self.angle)[1] * self.jitter

    @property
    def bottom(self) -> float:
        return float(self.centre[2] - self.ext[2] / 2)

    @property
    def top(self) -> float:
        return float(self.centre[2] + self.ext[2] / 2)

    def footprint(self) -> Rect:
        e = self.ext
        return rect_at(float(self.centre[0]), float(self.centre[1]), float(e[0]), float(e[1]))

    def local_to_room(self, local: np.ndarray) -> np.ndarray:
        """Canonical-frame offset from the box centre (before turning) to a room position."""
        x, y, z = local
        for _ in range(self.turns % 4):
            x, y = -y, x
        return self.centre + np.array([x, y, z])


@dataclass
class Layout:
    rng: np.random.Generator
    room: Room
    ood: bool
    split: str = "train"
    switch_z: float = 1.15  # centre height of this room's switches (its building's style)
    outlet_high: float = 0.2  # share of its outlets at switch height
    items: list[Item] = field(default_factory=list)
    bindings: list[tuple[int, int]] = field(default_factory=list)  # one-to-one (trigger, responder)
    contacts: list[tuple[int, int]] = field(default_factory=list)  # (holder, held): containment.py
    dropped: list[str] = field(default_factory=list)  # categories that found no free place

    def _drop(self, category: str) -> None:
        self.dropped.append(category)

    # -- making items -----------------------------------------------------------------------
    def pick_variant(self, category: str) -> str:
        """Train scenes draw only train variants; test scenes mix them with test-only ones."""
        if self.ood and self.rng.random() < 0.7:  # mostly held-out shapes in the OOD split
            k = int(self.rng.integers(IN_DISTRIBUTION_VARIANTS, VARIANTS_PER_CATEGORY))
        elif self.ood:
            k = int(self.rng.integers(0, VARIANTS_PER_CATEGORY))
        elif self.split == "test" and self.rng.random() < UNSEEN_IN_TEST:
            k = int(self.rng.integers(TRAIN_VARIANTS, IN_DISTRIBUTION_VARIANTS))
        else:
            k = int(self.rng.integers(0, TRAIN_VARIANTS))
        return f"{category}/{k:02d}"

    def make(self, category: str, mount: str, variant: str | None = None, turns: int = 0) -> Item:
        """Each instance gets its own size within what its category spans (the shell keeps its own)."""
        variant = variant or self.pick_variant(category)
        geom = variant_shape(variant)
        lo, hi = size_jitter_range(category, geom.extents) if mount != "shell" else (1.0, 1.0)
        return Item(category, variant, geom, turns, float(self.rng.uniform(lo, hi)), mount)

    def add(self, item: Item) -> int:
        self.items.append(item)
        return len(self.items) - 1

    # -- floor ------------------------------------------------------------------------------
    def place_floor(self, category: str, centre_mode: bool | None = None) -> int | None:
        item = self.make(category, "floor")
        in_centre = category in CENTRE_FLOOR if centre_mode is None else centre_mode
        for attempt in range(2 * TRIES):
            if in_centre or attempt >= TRIES:  # a crowded wall: stand it in the room instead
                item.turns = int(self.rng.integers(0, 4))
                item.yaw = float(self.rng.uniform(0, np.pi / 2)) if category in FREE_FLOOR else 0.0
                e = item.ext
                x = self.rng.uniform(e[0] / 2 + 0.3, max(e[0] / 2 + 0.31, self.room.width - e[0] / 2 - 0.3))
                y = self.rng.uniform(e[1] / 2 + 0.3, max(e[1] / 2 + 0.31, self.room.depth - e[1] / 2 - 0.3))
                item.wall = -1
            else:
                wall = int(self.rng.integers(0, 4))
                item.turns, item.wall, item.yaw = wall, wall, 0.0
                e = item.size
                length = self.room.wall_length(wall)
                if length < e[0] + 0.1:
                    continue
                t = self.rng.uniform(e[0] / 2 + 0.02, length - e[0] / 2 - 0.02)
                x, y = self.room.wall_point(wall, t, e[1] / 2 + float(self.rng.uniform(0.01, 0.04)))
            item.centre = np.array([x, y, item.ext[2] / 2])
            if self.room.floor_free(item.footprint()):
                self.room.floor.append(item.footprint())
                self.room.along_wall(item.footprint(), item.top)
                return self.add(item)
        self._drop(category)
        return None

    def place_cover(self, category: str) -> int:
        """A rug or mat flat on the floor, anywhere in the room; furniture may stand on it."""
        item = self.make(category, "cover")
        item.turns = int(self.rng.integers(0, 4))
        e = item.ext
        x = self.rng.uniform(min(e[0] / 2, self.room.width / 2), max(self.room.width - e[0] / 2, self.room.width / 2))
        y = self.rng.uniform(min(e[1] / 2, self.room.depth / 2), max(self.room.depth - e[1] / 2, self.room.depth / 2))
        item.centre = np.array([x, y, e[2] / 2])
        return self.add(item)

    # -- walls ------------------------------------------------------------------------------
    def place_wall(
        self,
        category: str,
        wall: int | None = None,
        t: float | None = None,
        z: float | None = None,
        variant: str | None = None,
        n0: float = 0.0,
        check: bool = True,
        min_bottom: float | None = None,
        fallback: bool = True,
        spread: float = 1.5,
    ) -> int | None:
        """A wall item with its back on the wall (or n0 in front of it). Fixed t/z are tried first;
        check=False for items that cover another wall item on purpose (blinds over a window);
        fallback=False keeps the item within `spread` of t or drops it (a switch panel by the door)."""
        item = self.make(category, "wall", variant)
        zr = WALL_Z.get(category, (1.2, 1.6))
        if category == "Outlet" and self.rng.random() < self.outlet_high:  # above a counter, or accessible
            zr = (self.switch_z - 0.2, self.switch_z + 0.05)
        for attempt in range(TRIES):
            k = wall if wall is not None else int(self.rng.integers(0, 4))
            w, d, h = item.size
            length = self.room.wall_length(k)
            if length < w + 0.2:
                continue
            if t is not None and (attempt < TRIES // 2 or not fallback):
                jitter = self.rng.normal(0, 0.04 * attempt) if attempt else 0.0
                tt = t + float(np.clip(jitter, -spread, spread))
            else:
                tt = float(self.rng.uniform(w / 2 + 0.05, length - w / 2 - 0.05))
            zc = z if z is not None else float(self.rng.uniform(*zr))
            if min_bottom is not None:
                zc = max(zc, min_bottom + h / 2)
            zc = min(zc, self.room.height - h / 2 - 0.03)
            tt = float(np.clip(tt, w / 2 + 0.01, length - w / 2 - 0.01))  # never past the corner
            free = self.room.wall_free(k, tt - w / 2, tt + w / 2, zc - h / 2, zc + h / 2, over_furniture=True)
            if check and not free:
                continue
            x, y = self.room.wall_point(k, tt, n0 + d / 2)
            item.turns, item.wall, item.centre = k, k, np.array([x, y, zc])
            self.room.take_wall(k, tt - w / 2, tt + w / 2, zc - h / 2, zc + h / 2)
            return self.add(item)
        self._drop(category)
        return None

    def wall_t(self, item: Item) -> float:
        """Position along its wall of a wall item or of furniture standing against a wall."""
        x, y = float(item.centre[0]), float(item.centre[1])
        return [x, y, self.room.width - x, self.room.depth - y][item.wall]

    # -- ceiling ----------------------------------------------------------------------------
    def place_ceiling(self, category: str, avoid: float = 0.9) -> int | None:
        item = self.make(category, "ceiling")
        for _ in range(TRIES):
            e = item.ext
            x = self.rng.uniform(0.2 + e[0] / 2, max(0.21 + e[0] / 2, self.room.width - 0.2 - e[0] / 2))
            y = self.rng.uniform(0.2 + e[1] / 2, max(0.21 + e[1] / 2, self.room.depth - 0.2 - e[1] / 2))
            item.centre = np.array([x, y, self.room.height - e[2] / 2])
            others = [it for it in self.items if it.mount == "ceiling"]
            if all(np.hypot(*(it.centre[:2] - item.centre[:2])) > avoid for it in others):
                return self.add(item)
        self._drop(category)
        return None

    # -- surfaces ---------------------------------------------------------------------------
    def supports(self, names: tuple[str, ...]) -> list[int]:
        return [i for i, it in enumerate(self.items) if it.category in names and len(it.geom.levels)]

    def place_on(
        self,
        category: str,
        support_names: tuple[str, ...],
        mount: str = "surface",
        variant: str | None = None,
        near: np.ndarray | None = None,
    ) -> int | None:
        """On a preferred support (the one nearest `near` first), else on any support."""
        item = self.make(category, mount, variant)
        preferred = self.supports(support_names)
        if near is not None:  # the support(s) closest to the anchor, whatever they are
            closest = sorted(self.supports(tuple(by_name())), key=lambda s: self.items[s].footprint().distance(near))
            for s in closest[:2]:
                for _ in range(TRIES // 2):
                    if self._try_surface(item, s, near):
                        return self.add(item)
        for candidates in (preferred, self.supports(tuple(by_name()))):
            for _ in range(TRIES if candidates else 0):
                s = int(candidates[int(self.rng.integers(0, len(candidates)))])
                if self._try_surface(item, s, None):
                    return self.add(item)
        self._drop(category)
        return None

    def _try_surface(self, item: Item, s: int, near: np.ndarray | None) -> bool:
        sup = self.items[s]
        levels = np.sort(sup.geom.levels) * sup.jitter
        if near is not None:  # the shelf level nearest the anchor
            li = int(np.argmin(np.abs(sup.bottom + levels - near[2])))
        else:
            li = int(self.rng.integers(0, len(levels)))
        z0 = sup.bottom + float(levels[li])
        headroom = float(levels[li + 1] - levels[li]) - 0.03 if li + 1 < len(levels) else self.room.height - z0 - 0.3
        item.turns, item.yaw = int(self.rng.integers(0, 4)), float(self.rng.uniform(0, np.pi / 2))  # any angle
        e = item.ext
        if e[2] > headroom:
            return False
        area = sup.footprint()
        soft = sup.category in ("Sofa", "ArmChair", "Bed")  # keep off the arms and the headboard
        inset = 0.1 * min(area.x1 - area.x0, area.y1 - area.y0) if soft else 0.02
        area = Rect(area.x0 + inset, area.y0 + inset, area.x1 - inset, area.y1 - inset)
        if area.x1 - area.x0 < e[0] or area.y1 - area.y0 < e[1]:
            return False
        if near is not None:
            angle, r = self.rng.uniform(0, 2 * np.pi), self.rng.uniform(0.05, 0.2 + max(e[0], e[1]) / 2)  # beside it
            x = float(np.clip(near[0] + r * np.cos(angle), area.x0 + e[0] / 2, area.x1 - e[0] / 2))
            y = float(np.clip(near[1] + r * np.sin(angle), area.y0 + e[1] / 2, area.y1 - e[1] / 2))
        else:
            x = self.rng.uniform(area.x0 + e[0] / 2, area.x1 - e[0] / 2)
            y = self.rng.uniform(area.y0 + e[1] / 2, area.y1 - e[1] / 2)
        item.centre = np.array([x, y, z0 + e[2] / 2])
        key = (s, li)
        if not self.room.surface_free(key, item.footprint(), area):
            return False
        self.room.take_surface(key, item.footprint())
        item.support = s
        return True


def keep_out(room: Room, wall: int, t: float, width: float, depth: float) -> None:
    """Reserve floor in front of a door so that furniture never blocks it."""
    x, y = room.wall_point(wall, t, depth / 2)
    w, d = (width, depth) if wall % 2 == 0 else (depth, width)
    room.floor.append(rect_at(x, y, w + 2 * GAP, d))
