"""Mesh families for furniture and the room shell. Each builder fits its parts in w x d x h.

A builder draws part counts and proportions from the variant's generator; it must be a pure
function of (rng state, w, d, h) so a variant always gives the same mesh.
"""

from __future__ import annotations

import numpy as np
import trimesh

from services.env.benchmark.families.primitives import box, box_on, cylinder, frustum, grid, legs, rod, torus

Parts = list[trimesh.Trimesh]
Rng = np.random.Generator


def cabinet(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Carcass + top + a grid of drawer or door fronts with handles (counts vary)."""
    plinth = rng.uniform(0.0, 0.1) if h > 0.4 else 0.0
    top = rng.uniform(0.02, 0.05)
    parts = [
        box_on(0, -0.02, plinth, (w * 0.98, d - 0.04, h - plinth - top)),
        box_on(0, 0, h - top, (w, d, top)),
    ]
    if plinth > 0:
        parts.append(box_on(0, -0.05, 0.0, (w * 0.9, d - 0.1, plinth)))
    cols, rows = int(rng.integers(1, 4)), int(rng.integers(1, 5))
    body = h - plinth - top
    for x in grid(cols, w * 0.96):
        for z in grid(rows, body):
            zc = plinth + body / 2 + z
            parts.append(box((x, d / 2 - 0.03, zc), (w * 0.96 / cols - 0.01, 0.02, body / rows - 0.01)))
            if rng.random() < 0.5:
                parts.append(box((x, d / 2 - 0.005, zc + body / rows * 0.3), (min(0.12, w / cols / 2), 0.02, 0.015)))
            else:
                parts.append(cylinder(0.012, 0.025, (x, d / 2 - 0.01, zc), axis="y", sections=10))
    return parts


def table(rng: Rng, w: float, d: float, h: float) -> Parts:
    top = rng.uniform(0.025, 0.06)
    parts: Parts = [box_on(0, 0, h - top, (w, d, top))]
    if rng.random() < 0.25:  # pedestal table
        parts += [
            cylinder(rng.uniform(0.04, 0.08), h - top, (0, 0, (h - top) / 2)),
            box_on(0, 0, 0, (w * 0.5, d * 0.5, 0.03)),
        ]
    else:
        thick = rng.uniform(0.03, 0.07)
        parts += legs(w, d, h - top, thick, rng.uniform(0.03, 0.12), bool(rng.random() < 0.5))
        if rng.random() < 0.5:  # lower shelf
            parts.append(box_on(0, 0, (h - top) * rng.uniform(0.15, 0.35), (w * 0.85, d * 0.85, 0.02)))
    return parts


def shelf(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Side panels and boards; the boards' top faces are recorded as support levels."""
    side, board = rng.uniform(0.015, 0.03), 0.02
    parts: Parts = [box_on(sx * (w / 2 - side / 2), 0, 0, (side, d, h)) for sx in (-1, 1)]
    count = 2 if h < 0.6 else 4
    boards = np.linspace(0.0, h - board, count)
    for z in boards:
        parts.append(box_on(0, 0, float(z), (w, d, board)))
    if rng.random() < 0.6:
        parts.append(box_on(0, -d / 2 + 0.005, 0, (w, 0.01, h)))
    parts[0].metadata["levels"] = [float(z) + board for z in boards]
    return parts


def chair(rng: Rng, w: float, d: float, h: float) -> Parts:
    seat = h * rng.uniform(0.45, 0.6) if h > 0.75 else h - 0.03
    parts: Parts = [box_on(0, 0, seat - 0.04, (w, d, 0.04))]
    parts += legs(w, d, seat - 0.04, rng.uniform(0.025, 0.05), 0.03, bool(rng.random() < 0.5))
    if h > 0.75:  # backrest: slats or a panel
        slats = int(rng.integers(1, 5))
        for x in grid(slats, w * 0.9):
            parts.append(box_on(x, -d / 2 + 0.02, seat, (w * 0.9 / slats - 0.02, 0.03, h - seat)))
    return parts


def sofa(rng: Rng, w: float, d: float, h: float) -> Parts:
    seat = 0.5 * h
    arm = rng.uniform(0.08, 0.2)
    parts: Parts = [
        box_on(0, 0, rng.uniform(0.0, 0.12), (w, d, seat - 0.1)),
        box_on(0, -d / 2 + 0.1, 0.1, (w, 0.2, h - 0.1)),
    ]
    for sx in (-1, 1):
        parts.append(box_on(sx * (w / 2 - arm / 2), 0.02, 0.1, (arm, d - 0.04, seat * rng.uniform(1.1, 1.4))))
    cushions = int(rng.integers(1, 4))
    for x in grid(cushions, w - 2 * arm):
        parts.append(box_on(x, 0.05, seat - 0.1, ((w - 2 * arm) / cushions - 0.02, d - 0.3, 0.1)))
    return parts


def pouf(rng: Rng, w: float, d: float, h: float) -> Parts:
    if rng.random() < 0.5:
        return [box_on(0, 0, 0, (w, d, h * 0.8)), box_on(0, 0, h * 0.8, (w * 0.95, d * 0.95, h * 0.2))]
    ring = torus(min(w, d) / 2 - h / 3, h / 3, (0, 0, h / 3))
    ring.apply_scale([1, d / w, 1])
    return [ring, cylinder(min(w, d) / 2 * 0.8, h * 0.4, (0, 0, h * 0.2))]


def bed(rng: Rng, w: float, d: float, h: float) -> Parts:
    mattress_top = 0.5 * h
    frame = mattress_top * rng.uniform(0.4, 0.7)
    parts: Parts = [
        box_on(0, 0, 0.05, (w, d, frame - 0.05)),
        box_on(0, 0.02, frame, (w * 0.96, d * 0.96, mattress_top - frame)),
    ]
    parts += legs(w, d, 0.05, 0.06, 0.05, False)
    parts.append(box_on(0, -d / 2 + 0.03, 0, (w, 0.06, h)))
    if rng.random() < 0.5:  # footboard
        parts.append(box_on(0, d / 2 - 0.03, 0, (w, 0.05, mattress_top * rng.uniform(1.0, 1.4))))
    return parts


def bin_(rng: Rng, w: float, d: float, h: float) -> Parts:
    if rng.random() < 0.5:
        parts = [frustum(min(w, d) / 2 * rng.uniform(0.75, 0.95), min(w, d) / 2, h * 0.92, 0.0)]
        parts.append(cylinder(min(w, d) / 2, h * 0.08, (0, 0, h * 0.96)))
    else:
        parts = [box_on(0, 0, 0, (w, d, h * 0.92)), box_on(0, 0, h * 0.92, (w * 1.0, d * 1.0, h * 0.08))]
    if rng.random() < 0.5:  # pedal
        parts.append(box((0, d / 2, 0.03), (w * 0.3, 0.06, 0.02)))
    return parts


def fireplace(rng: Rng, w: float, d: float, h: float) -> Parts:
    opening = rng.uniform(0.4, 0.6)
    parts = [box_on(sx * w * (0.5 - (1 - opening) / 4), 0, 0, (w * (1 - opening) / 2, d, h * 0.85)) for sx in (-1, 1)]
    parts += [
        box_on(0, 0, h * 0.6, (w * opening, d, h * 0.25)),
        box_on(0, 0, h * 0.85, (w, d, h * 0.15)),
        box_on(0, -d / 2 + 0.03, 0, (w * opening, 0.06, h * 0.6)),
    ]
    return parts


def bathtub(rng: Rng, w: float, d: float, h: float) -> Parts:
    wall = rng.uniform(0.05, 0.1)
    parts = [box_on(0, 0, 0, (w, d, 0.1))]
    parts += [box_on(sx * (w / 2 - wall / 2), 0, 0.1, (wall, d, h - 0.1)) for sx in (-1, 1)]
    parts += [box_on(0, sy * (d / 2 - wall / 2), 0.1, (w - 2 * wall, wall, h - 0.1)) for sy in (-1, 1)]
    if rng.random() < 0.5:
        parts += legs(w, d, 0.1, 0.06, 0.08, True)
    return parts


def toilet(rng: Rng, w: float, d: float, h: float) -> Parts:
    seat_h = rng.uniform(0.38, 0.45)
    bowl = frustum(w * 0.3, w / 2, seat_h - 0.04, 0.0, (0, d * 0.12))
    bowl.apply_scale([1, 1.25, 1])
    parts = [bowl, torus(w * 0.38, 0.025, (0, d * 0.15, seat_h - 0.02))]
    tank_d = rng.uniform(0.15, 0.22)
    parts.append(box_on(0, -d / 2 + tank_d / 2, seat_h - 0.05, (w * rng.uniform(0.85, 1.0), tank_d, h - seat_h + 0.05)))
    parts.append(box((w * 0.3, -d / 2 + tank_d, h - 0.05), (0.05, 0.02, 0.02)))
    return parts


def slab(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Rugs, mats, boards: a thin plate, sometimes rounded, sometimes fringed."""
    if rng.random() < 0.3:
        disk = cylinder(0.5, h, (0, 0, h / 2), sections=32)
        disk.apply_scale([w, d, 1])
        return [disk]
    parts = [box_on(0, 0, 0, (w, d, h))]
    if rng.random() < 0.4:
        parts += [box_on(sx * (w / 2 + 0.02), 0, 0, (0.04, d, h * 0.5)) for sx in (-1, 1)]
    return parts


def floor(rng: Rng, w: float, d: float, h: float) -> Parts:
    """A floor plate (unit width; the room scales it) with a baseboard rim and some tiles."""
    parts = [box_on(0, 0, -h, (w, d, h))]
    rim = 0.01
    parts += [box_on(sx * (w / 2 - rim / 2), 0, 0, (rim, d, 0.02)) for sx in (-1, 1)]
    parts += [box_on(0, sy * (d / 2 - rim / 2), 0, (w, rim, 0.02)) for sy in (-1, 1)]
    tiles = int(rng.integers(0, 4))
    for k in range(tiles):
        parts.append(
            box_on(
                rng.uniform(-0.3, 0.3) * w,
                rng.uniform(-0.3, 0.3) * d,
                0,
                (w * 0.2, d * 0.15, 0.002 * (k + 1)),
            )
        )
    return parts


def door(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, 0, 0, (w, d, h))]
    panels = int(rng.integers(0, 5))
    for z in grid(panels, h * 0.8, 0.0) if panels else []:
        parts.append(box((0, d / 2 + 0.005, h * 0.5 + z), (w * 0.7, 0.01, h * 0.8 / panels - 0.06)))
    side = rng.choice([-1, 1])
    if rng.random() < 0.5:
        parts.append(rod((side * w * 0.38, d / 2, 1.0), (side * w * 0.38, d / 2 + 0.06, 1.0), 0.01))
        parts.append(rod((side * w * 0.38, d / 2 + 0.06, 1.0), (side * w * 0.28, d / 2 + 0.06, 1.0), 0.01))
    else:
        parts.append(cylinder(0.03, 0.06, (side * w * 0.38, d / 2 + 0.03, 1.0), axis="y"))
    return parts


def window(rng: Rng, w: float, d: float, h: float) -> Parts:
    frame = rng.uniform(0.03, 0.07)
    parts = [box_on(0, 0, 0, (w, d, frame)), box_on(0, 0, h - frame, (w, d, frame))]
    parts += [box_on(sx * (w / 2 - frame / 2), 0, 0, (frame, d, h)) for sx in (-1, 1)]
    parts.append(box_on(0, -d / 4, frame, (w - 2 * frame, 0.01, h - 2 * frame)))  # pane
    panes = int(rng.integers(1, 4))
    for k in range(1, panes):  # mullions between panes
        parts.append(box_on(-w / 2 + w * k / panes, 0, 0, (frame * 0.6, d * 0.8, h)))
    if rng.random() < 0.5:  # sill
        parts.append(box_on(0, d / 2 + 0.04, -0.02, (w * 1.1, 0.1, 0.03)))
    return parts


def frame(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Paintings, posters, mirrors, calendars: a panel, with a border of varying width."""
    border = rng.uniform(0.0, 0.08) * min(w, h)
    parts = [box_on(0, 0, 0, (w - 2 * border, d * 0.5, h - 2 * border) if border else (w, d * 0.5, h))]
    if border:
        parts[0].apply_translation([0, 0, border])
        parts += [box_on(0, 0, 0, (w, d, border)), box_on(0, 0, h - border, (w, d, border))]
        parts += [box_on(sx * (w / 2 - border / 2), 0, 0, (border, d, h)) for sx in (-1, 1)]
    return parts


def curtain(rng: Rng, w: float, d: float, h: float) -> Parts:
    folds = int(rng.integers(6, 16))
    parts: Parts = [rod((-w / 2, 0, h - 0.02), (w / 2, 0, h - 0.02), 0.015)]
    for k, x in enumerate(grid(folds, w)):
        y = (d / 4) * (1 if k % 2 else -1)
        parts.append(box_on(float(x), y, 0, (w / folds * 1.1, 0.01, h - 0.05)))
    return parts


def blinds(rng: Rng, w: float, d: float, h: float) -> Parts:
    slats = int(rng.integers(10, 24))
    parts: Parts = [box_on(0, 0, h - 0.05, (w, d, 0.05))]
    for z in np.linspace(0.02, h - 0.08, slats):
        parts.append(box_on(0, 0, float(z), (w * 0.98, d * 0.8, 0.004)))
    parts.append(rod((w * 0.4, d / 2, h - 0.05), (w * 0.4, d / 2, h * rng.uniform(0.3, 0.7)), 0.004))
    return parts
