"""Mesh families for appliances, lights, controls and bathroom fixtures.

Controls (wall plates, knobs, levers) are deliberately generic: every wall switch comes from
the same `wall_plate` family whatever it drives, so only layout and interaction reveal the target.
"""

from __future__ import annotations

import numpy as np

from services.env.benchmark.families.furniture import Parts, Rng
from services.env.benchmark.families.primitives import (
    box,
    box_on,
    cylinder,
    frustum,
    grid,
    polyline,
    rod,
    sphere,
    torus,
)


def fridge(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, -0.03, 0, (w, d - 0.06, h))]
    split = rng.uniform(0.3, 0.7)
    doors = [(0.0, h * split), (h * split, h)] if rng.random() < 0.7 else [(0.0, h)]
    for z0, z1 in doors:
        parts.append(box_on(0, d / 2 - 0.03, z0 + 0.005, (w, 0.05, z1 - z0 - 0.01)))
        hx = w * rng.uniform(0.3, 0.42) * rng.choice([-1, 1])
        parts.append(box((hx, d / 2 + 0.02, (z0 + z1) / 2), (0.025, 0.03, min(0.4, (z1 - z0) * 0.5))))
    return parts


def stove(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Body only; burners and knobs are separate objects placed by the layout."""
    parts = [box_on(0, 0, 0, (w, d, h - 0.02)), box_on(0, 0, h - 0.02, (w, d, 0.02))]
    parts.append(box((0, d / 2, h * 0.45), (w * 0.8, 0.02, h * 0.45)))  # oven door
    parts.append(rod((-w * 0.3, d / 2 + 0.04, h * 0.7), (w * 0.3, d / 2 + 0.04, h * 0.7), 0.012))
    if rng.random() < 0.5:  # backsplash panel
        parts.append(box_on(0, -d / 2 + 0.02, h, (w, 0.04, rng.uniform(0.06, 0.15))))
    parts[0].metadata["levels"] = [h]  # the cooktop, where burners (and pans) rest
    return parts


def burner(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    parts = [cylinder(r * rng.uniform(0.4, 0.7), h * 0.5, (0, 0, h * 0.25))]
    parts += [torus(r * f, h * 0.25, (0, 0, h * 0.6)) for f in np.linspace(0.55, 0.85, int(rng.integers(1, 3)))]
    for k in range(int(rng.integers(3, 6))):  # pan supports
        a = 2 * np.pi * k / 5
        parts.append(
            box(
                (np.cos(a) * r * 0.8, np.sin(a) * r * 0.8, h * 0.8),
                (0.01 + r * 0.4 * abs(np.cos(a)), 0.01 + r * 0.4 * abs(np.sin(a)), h * 0.3),
            )
        )
    return parts


def knob(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, h) / 2
    parts = [cylinder(r, d * 0.6, (0, d * 0.3, h / 2), axis="y")]
    parts.append(box((0, d * 0.8, h / 2 + r * 0.3), (r * 0.3, d * 0.4, r * rng.uniform(0.8, 1.2))))
    return parts


def sink(rng: Rng, w: float, d: float, h: float) -> Parts:
    wall = 0.02
    basins = int(rng.integers(1, 3))
    parts = [box_on(0, 0, 0, (w, d, 0.02))]
    parts += [box_on(sx * (w / 2 - wall / 2), 0, 0, (wall, d, h)) for sx in (-1, 1)]
    parts += [box_on(0, sy * (d / 2 - wall / 2), 0, (w, wall, h)) for sy in (-1, 1)]
    for x in grid(basins, w)[1:] - w / basins / 2:
        parts.append(box_on(float(x), 0, 0, (wall, d, h)))
    parts.append(cylinder(0.03, 0.01, (0, 0, 0.025)))  # drain
    return parts


def faucet(rng: Rng, w: float, d: float, h: float) -> Parts:
    """A bent spout (a chain of rods) with one or two handles."""
    reach = d * rng.uniform(0.6, 0.9)
    pts = [
        (0, -d / 2, 0),
        (0, -d / 2, h * 0.85),
        (0, -d / 2 + reach * 0.5, h),
        (0, -d / 2 + reach, h * rng.uniform(0.6, 0.85)),
    ]
    parts = polyline(pts, rng.uniform(0.01, 0.018)) + [cylinder(0.025, 0.03, (0, -d / 2, 0.015))]
    handles = int(rng.integers(1, 3))
    xs = [0.0] if handles == 1 else [-w / 2 + 0.02, w / 2 - 0.02]
    for x in xs:
        y = -d / 2 + (0.05 if handles == 1 else 0)
        parts.append(cylinder(0.015, 0.05, (x, y, 0.025 + h * 0.2 * (handles == 1))))
        parts.append(rod((x, y, 0.05), (x, y + 0.05, 0.06), 0.006))
    return parts


def appliance_box(rng: Rng, w: float, d: float, h: float, door_frac: float) -> Parts:
    parts = [box_on(0, -0.01, 0, (w, d - 0.02, h))]
    door_w = w * door_frac
    side = rng.choice([-1, 1])
    parts.append(box((side * (w / 2 - door_w / 2 - 0.01), d / 2 - 0.01, h / 2), (door_w, 0.02, h * 0.85)))
    return parts


def microwave(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Body, door, handle and a button panel whose button count varies."""
    door_frac = rng.uniform(0.65, 0.75)
    parts = appliance_box(rng, w, d, h, door_frac)
    panel_x = w / 2 - w * (1 - door_frac) / 2 - 0.005
    buttons = int(rng.integers(2, 9))
    for z in grid(buttons, h * 0.7):
        parts.append(box((panel_x, d / 2, h / 2 + z), (w * 0.12, 0.015, h * 0.5 / buttons)))
    parts.append(box((panel_x - w * 0.15, d / 2 + 0.02, h / 2), (0.02, 0.03, h * 0.6)))  # handle
    return parts


def toaster(rng: Rng, w: float, d: float, h: float) -> Parts:
    slots = int(rng.integers(1, 3))
    parts = [box_on(0, 0, 0.01, (w, d, h - 0.01))]
    parts += [box_on(0, float(y), h - 0.005, (w * 0.7, 0.03, 0.01)) for y in grid(slots, d * 0.7)]
    parts.append(box((w / 2 + 0.01, 0, h * 0.7), (0.02, 0.03, 0.015)))  # lever
    parts += legs_small(w, d)
    return parts


def legs_small(w: float, d: float) -> Parts:
    return [box_on(sx * w * 0.4, sy * d * 0.4, 0, (0.02, 0.02, 0.012)) for sx in (-1, 1) for sy in (-1, 1)]


def coffee_machine(rng: Rng, w: float, d: float, h: float) -> Parts:
    base = h * rng.uniform(0.08, 0.15)
    parts = [box_on(0, 0, 0, (w, d, base)), box_on(0, -d * 0.3, base, (w, d * 0.4, h - base))]
    parts.append(box_on(0, 0.05, h * 0.8, (w, d * 0.9, h * 0.2)))
    parts.append(cylinder(0.015, 0.04, (0, d * 0.2, h * 0.75)))  # spout
    parts += [sphere(0.01, (float(x), d * 0.5, h * 0.9)) for x in grid(int(rng.integers(1, 4)), w * 0.6)]
    return parts


def kettle(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2 * 0.8
    parts = [frustum(r, r * rng.uniform(0.6, 1.0), h * 0.75, 0.02), cylinder(r * 1.05, 0.02, (0, 0, 0.01))]
    parts += polyline([(r * 0.7, 0, h * 0.3), (w / 2, 0, h * 0.65)], 0.012)
    handle = torus(h * 0.18, 0.012, (-r * 0.8, 0, h * 0.6), axis="y")
    return parts + [handle, sphere(0.015, (0, 0, h * 0.78))]


def blender(rng: Rng, w: float, d: float, h: float) -> Parts:
    base_h = h * rng.uniform(0.2, 0.3)
    parts = [box_on(0, 0, 0, (w, d, base_h))]
    parts.append(frustum(w * 0.3, w * 0.45, h - base_h - 0.03, base_h))
    parts.append(cylinder(w * 0.46, 0.03, (0, 0, h - 0.015)))
    return parts


def washer(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, 0, 0, (w, d, h))]
    parts.append(torus(w * rng.uniform(0.25, 0.33), 0.03, (0, d / 2, h * 0.45), axis="y"))
    parts += [
        cylinder(0.02, 0.02, (float(x), d / 2, h * 0.9), axis="y") for x in grid(int(rng.integers(1, 4)), w * 0.6)
    ]
    return parts


def range_hood(rng: Rng, w: float, d: float, h: float) -> Parts:
    chimney = w * rng.uniform(0.25, 0.4)
    return [
        frustum(w / 2, chimney / 2, h * 0.4, 0.0, (0, 0)),
        box_on(0, -d / 2 + chimney / 2, h * 0.4, (chimney, chimney, h * 0.6)),
        box_on(0, 0, 0, (w, d, 0.04)),
    ]


def air_conditioner(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, 0, 0.03, (w, d, h - 0.03))]
    parts += [
        box_on(0, d / 2 - 0.02, float(z), (w * 0.9, 0.02, 0.006))
        for z in np.linspace(0.01, 0.06, int(rng.integers(2, 5)))
    ]
    return parts


def tv(rng: Rng, w: float, d: float, h: float) -> Parts:
    bezel = rng.uniform(0.005, 0.03)
    parts = [
        box_on(0, 0, 0, (w, d * 0.3, h)),
        box_on(0, d * 0.2, bezel, (w - 2 * bezel, 0.005, h - 2 * bezel)),
    ]
    parts.append(box_on(0, -d * 0.3, h * 0.2, (w * 0.4, d * 0.4, h * 0.5)))  # wall box
    return parts


def laptop(rng: Rng, w: float, d: float, h: float) -> Parts:
    """A base with keys and a lid opened at a varying angle (leaning back, towards -y)."""
    import trimesh

    angle = rng.uniform(0.3, 0.5) * np.pi
    lid_len = d * rng.uniform(0.85, 1.0)
    panel = box((0, 0, lid_len / 2), (w, 0.008, lid_len))
    panel.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2 - angle, [1, 0, 0]))
    panel.apply_translation([0, -d / 2, 0.015])
    keys = box_on(0, d * 0.1, 0.015, (w * 0.8, d * 0.4, 0.003))
    return [
        box_on(0, 0, 0, (w, d, 0.015)),
        panel,
        keys,
        rod((-w / 2, -d / 2, 0.012), (w / 2, -d / 2, 0.012), 0.006),
    ]


def vacuum(rng: Rng, w: float, d: float, h: float) -> Parts:
    if rng.random() < 0.5:  # upright
        return [
            box_on(0, 0, 0, (w, d * 0.6, 0.12)),
            box_on(0, -d * 0.1, 0.12, (w * 0.5, d * 0.4, h * 0.5)),
            rod((0, -d * 0.1, h * 0.5), (0, -d * 0.2, h), 0.015),
            rod((-0.1, -d * 0.2, h - 0.02), (0.1, -d * 0.2, h - 0.02), 0.015),
        ]
    return [
        cylinder(min(w, d) * 0.35, 0.25, (0, -d * 0.2, 0.125)),
        rod((0, 0, 0.02), (0, d * 0.3, h), 0.015),
        box_on(0, d * 0.35, 0, (w * 0.6, 0.05, 0.04)),
    ]


def safe(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, 0, 0, (w, d, h)), box((0, d / 2 + 0.005, h / 2), (w * 0.85, 0.01, h * 0.85))]
    parts.append(cylinder(rng.uniform(0.03, 0.05), 0.02, (w * 0.15, d / 2 + 0.015, h * 0.55), axis="y"))
    return parts + [rod((-w * 0.2, d / 2 + 0.01, h * 0.5), (-w * 0.2, d / 2 + 0.06, h * 0.5), 0.01)]


def lamp(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Base, stem and shade; desk and floor lamps differ by size only."""
    r = min(w, d) / 2
    shade_h = h * rng.uniform(0.15, 0.3)
    parts = [cylinder(r * rng.uniform(0.5, 0.9), 0.03, (0, 0, 0.015))]
    bend = rng.random() < 0.4
    top = (r * 0.3 if bend else 0.0, 0, h - shade_h)
    parts += (
        polyline([(0, 0, 0.03), (0, 0, (h - shade_h) * 0.7), top], 0.012) if bend else [rod((0, 0, 0.03), top, 0.012)]
    )
    parts.append(frustum(r, r * rng.uniform(0.4, 0.9), shade_h, h - shade_h, (top[0] * 0.5, 0)))
    return parts


def sconce(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, -d / 2 + 0.01, h * 0.2, (w * 0.6, 0.02, h * 0.4))]
    parts.append(rod((0, -d / 2, h * 0.4), (0, d * 0.1, h * 0.5), 0.01))
    parts.append(frustum(w / 2 * rng.uniform(0.5, 1.0), w / 2, h * 0.5, h * 0.5, (0, d * 0.15)))
    return parts


def ceiling_lamp(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Canopy at the top (z = h), a rod, then a shade or a globe."""
    parts = [cylinder(0.06, 0.02, (0, 0, h - 0.01)), rod((0, 0, h - 0.02), (0, 0, h * 0.45), 0.008)]
    if rng.random() < 0.5:
        parts.append(frustum(w / 2, w / 2 * rng.uniform(0.2, 0.6), h * 0.45, 0.0))
    else:
        parts.append(sphere(w / 2, (0, 0, w / 2), scale=(1, d / w, h * 0.9 / w)))
    return parts


def ceiling_fan(rng: Rng, w: float, d: float, h: float) -> Parts:
    blades = int(rng.integers(3, 6))
    parts = [rod((0, 0, h), (0, 0, 0.1), 0.012), cylinder(0.09, 0.1, (0, 0, 0.05))]
    for k in range(blades):
        a = 2 * np.pi * k / blades
        tip = np.array([np.cos(a), np.sin(a)]) * w / 2
        blade = box((tip[0] / 2, tip[1] / 2, 0.06), (w / 2, 0.12, 0.01))
        blade.apply_transform(_rot_z(a, (tip[0] / 2, tip[1] / 2)))
        parts.append(blade)
    return parts


def _rot_z(angle: float, about: tuple[float, float]) -> np.ndarray:
    import trimesh

    return trimesh.transformations.rotation_matrix(angle, [0, 0, 1], [about[0], about[1], 0])


def grille(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, 0, h * 0.6, (w, d, h * 0.4))]
    parts += [box_on(0, float(y), 0, (w * 0.9, 0.01, h * 0.6)) for y in grid(int(rng.integers(4, 10)), d * 0.9)]
    return parts


def disc(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [cylinder(w / 2, h * 0.7, (0, 0, h * 0.35), sections=28)]
    parts.append(cylinder(w / 2 * rng.uniform(0.2, 0.6), h * 0.3, (0, 0, h * 0.85)))
    return parts


def wall_plate(rng: Rng, w: float, d: float, h: float) -> Parts:
    """A plate with one to four rockers, buttons or sockets (switches and outlets alike)."""
    parts = [box_on(0, -d / 2 + d * 0.2, 0, (w, d * 0.4, h))]
    count = int(rng.integers(1, 5))
    style = rng.integers(0, 3)
    for z in grid(count, h * 0.8):
        zc = h / 2 + float(z)
        if style == 0:
            parts.append(box((0, d * 0.1, zc), (w * 0.5, d * 0.6, h * 0.7 / count)))
        elif style == 1:
            parts.append(cylinder(min(w * 0.2, h * 0.3 / count), d * 0.6, (0, d * 0.1, zc), axis="y"))
        else:
            parts.append(box((0, d * 0.1, zc), (w * 0.7, d * 0.4, h * 0.5 / count)))
    return parts


def thermostat(rng: Rng, w: float, d: float, h: float) -> Parts:
    if rng.random() < 0.5:
        return [
            cylinder(min(w, h) / 2, d, (0, 0, h / 2), axis="y"),
            torus(min(w, h) * 0.35, 0.005, (0, d / 2, h / 2), axis="y"),
        ]
    return [box_on(0, 0, 0, (w, d, h)), box((0, d / 2, h * 0.6), (w * 0.6, 0.004, h * 0.3))]


def shower_head(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = w / 2
    pts = [(0, -d / 2, h * 0.9), (0, d / 2 - r, h * rng.uniform(0.5, 0.9))]
    return [*polyline(pts, 0.012), frustum(r * 0.3, r, h * 0.3, 0.0, (0, d / 2 - r))]


def lever(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, h) / 2
    parts = [
        cylinder(r, 0.01, (0, -d / 2 + 0.005, h / 2), axis="y"),
        cylinder(r * 0.3, d * 0.6, (0, -d * 0.1, h / 2), axis="y"),
    ]
    parts.append(rod((0, d * 0.2, h / 2), (w / 2 * rng.uniform(0.6, 1.0), d / 2, h / 2), 0.008))
    return parts


def holder(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Wall brackets and a bar: toilet-paper, hand-towel and bath-towel holders alike."""
    span = w
    parts = [box_on(sx * (span / 2 - 0.02), -d / 2 + 0.005, h * 0.2, (0.04, 0.01, h * 0.6)) for sx in (-1, 1)]
    parts += [
        rod((sx * (span / 2 - 0.02), -d / 2, h / 2), (sx * (span / 2 - 0.02), d / 2 - 0.01, h / 2), 0.008)
        for sx in (-1, 1)
    ]
    if rng.random() < 0.5:
        parts.append(rod((-span / 2 + 0.02, d / 2 - 0.01, h / 2), (span / 2 - 0.02, d / 2 - 0.01, h / 2), 0.01))
    else:
        ring = min(span / 2, h / 2)
        parts.append(torus(ring, 0.008, (0, d / 2 - 0.01, h / 2 - ring), axis="y"))
    return parts
