"""Free-space bookkeeping for the layout: floor footprints, wall rectangles, support surfaces.

Walls are numbered 0 south (y = 0), 1 east (x = W), 2 north (y = D), 3 west (x = 0). An object
against wall k is turned by k quarter turns, so its canonical front (+y) faces into the room.
This module only answers "is this free?" and records what was placed; it never picks categories.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GAP = 0.02  # clearance between floor footprints and between objects on a surface


@dataclass(frozen=True)
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float

    def overlaps(self, other: Rect, gap: float = 0.0) -> bool:
        return (
            self.x0 < other.x1 + gap
            and other.x0 < self.x1 + gap
            and self.y0 < other.y1 + gap
            and other.y0 < self.y1 + gap
        )

    def distance(self, point: np.ndarray) -> float:
        """Distance in the plane from a point to this rectangle (0 inside)."""
        dx = max(self.x0 - point[0], 0.0, point[0] - self.x1)
        dy = max(self.y0 - point[1], 0.0, point[1] - self.y1)
        return float(np.hypot(dx, dy))

    def inside(self, other: Rect) -> bool:
        return self.x0 >= other.x0 and self.y0 >= other.y0 and self.x1 <= other.x1 and self.y1 <= other.y1


def rect_at(x: float, y: float, w: float, d: float) -> Rect:
    return Rect(x - w / 2, y - d / 2, x + w / 2, y + d / 2)


def turned(extents: np.ndarray, quarter_turns: int) -> np.ndarray:
    """Axis-aligned extents after turning by quarter turns about z."""
    return extents[[1, 0, 2]] if quarter_turns % 2 else extents.copy()


@dataclass
class Room:
    width: float  # x
    depth: float  # y
    height: float
    floor: list[Rect] = field(default_factory=list)  # furniture footprints and keep-out zones
    walls: dict[int, list[tuple[float, float, float, float]]] = field(default_factory=dict)  # (t0, t1, z0, z1)
    tall: dict[int, list[tuple[float, float, float]]] = field(default_factory=dict)  # (t0, t1, top) by wall
    surfaces: dict[tuple[int, int], list[Rect]] = field(default_factory=dict)  # (object, level) -> used

    def wall_length(self, wall: int) -> float:
        return self.width if wall % 2 == 0 else self.depth

    def wall_point(self, wall: int, t: float, n: float) -> tuple[float, float]:
        """Room xy of the point at distance t along wall `wall` (counter-clockwise) and n into the room."""
        w, d = self.width, self.depth
        return [(t, n), (w - n, t), (w - t, d - n), (n, d - t)][wall]

    def bounds(self) -> Rect:
        return Rect(0.0, 0.0, self.width, self.depth)

    def floor_free(self, rect: Rect) -> bool:
        return rect.inside(self.bounds()) and not any(rect.overlaps(r, GAP) for r in self.floor)

    def wall_free(self, wall: int, t0: float, t1: float, z0: float, z1: float, over_furniture: bool) -> bool:
        if t0 < 0.05 or t1 > self.wall_length(wall) - 0.05 or z1 > self.height - 0.02:
            return False
        for a0, a1, b0, b1 in self.walls.get(wall, []):
            if t0 < a1 + GAP and a0 < t1 + GAP and z0 < b1 + GAP and b0 < z1 + GAP:
                return False
        if over_furniture:  # wall items must clear the furniture standing against that wall
            return all(not (t0 < a1 and a0 < t1 and z0 < top + 0.05) for a0, a1, top in self.tall.get(wall, []))
        return True

    def take_wall(self, wall: int, t0: float, t1: float, z0: float, z1: float) -> None:
        self.walls.setdefault(wall, []).append((t0, t1, z0, z1))

    def along_wall(self, rect: Rect, top: float) -> None:
        """Record furniture footprint against the walls it touches, for later wall items."""
        for wall in range(4):
            t0, t1, dist = self._project(rect, wall)
            if dist < 0.15:
                self.tall.setdefault(wall, []).append((t0, t1, top))

    def _project(self, rect: Rect, wall: int) -> tuple[float, float, float]:
        w, d = self.width, self.depth
        if wall == 0:
            return rect.x0, rect.x1, rect.y0
        if wall == 1:
            return rect.y0, rect.y1, w - rect.x1
        if wall == 2:
            return w - rect.x1, w - rect.x0, d - rect.y1
        return d - rect.y1, d - rect.y0, rect.x0

    def surface_free(self, key: tuple[int, int], rect: Rect, area: Rect) -> bool:
        if not rect.inside(area):
            return False
        return not any(rect.overlaps(r, GAP / 2) for r in self.surfaces.get(key, []))

    def take_surface(self, key: tuple[int, int], rect: Rect) -> None:
        self.surfaces.setdefault(key, []).append(rect)
