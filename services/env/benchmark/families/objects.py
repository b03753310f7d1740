"""Mesh families for small objects: food, kitchenware, toiletries, desk and decor items.

Look-alike families (knife, roll, towel, book, pen) take no hint of the category that uses them.
"""

from __future__ import annotations

import numpy as np

from services.env.benchmark.families.furniture import Parts, Rng
from services.env.benchmark.families.primitives import (
    box,
    box_on,
    capsule,
    cylinder,
    frustum,
    grid,
    polyline,
    rod,
    sphere,
    torus,
)


def bread(rng: Rng, w: float, d: float, h: float) -> Parts:
    if rng.random() < 0.5:  # loaf: a box with a rounded crown
        crown = capsule(d / 2 * 0.9, w - d * 0.9, (0, 0, h * 0.55), axis="x")
        crown.apply_scale([1, 1, 0.9])
        return [box_on(0, 0, 0, (w * 0.95, d, h * 0.55)), crown]
    return [sphere(0.5, (0, 0, h / 2), scale=(w, d, h))]


def fruit(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [sphere(0.5, (0, 0, h / 2), scale=(w, d * rng.uniform(0.85, 1.0), h), subdivisions=2)]
    if rng.random() < 0.6:
        parts.append(rod((0, 0, h * 0.95), (rng.uniform(-0.01, 0.01), 0, h * 1.08), 0.003))
    return parts


def lettuce(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [sphere(0.5, (0, 0, h / 2), scale=(w * 0.8, d * 0.8, h))]
    for k in range(int(rng.integers(4, 8))):
        a = 2 * np.pi * k / 7
        parts.append(
            sphere(
                0.5,
                (np.cos(a) * w * 0.2, np.sin(a) * d * 0.2, h * 0.45),
                scale=(w * 0.5, d * 0.5, h * 0.8),
                subdivisions=1,
            )
        )
    return parts


def banana(rng: Rng, w: float, d: float, h: float) -> Parts:
    bend = rng.uniform(0.2, 0.5) * h
    xs = np.linspace(-w / 2, w / 2, 5)
    pts = [(float(x), 0.0, d / 2 + bend * (1 - (2 * x / w) ** 2)) for x in xs]
    return polyline(pts, d / 2)


def knife(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Handle plus blade; knives and butter knives draw from the same ranges."""
    handle = w * rng.uniform(0.35, 0.45)
    blade_w = d * rng.uniform(0.6, 1.0)
    parts = [box_on(-w / 2 + handle / 2, 0, 0, (handle, d * 0.7, h))]
    blade = box_on(handle / 2, 0, h * 0.3, (w - handle, blade_w, h * 0.2))
    if rng.random() < 0.5:  # tapered tip
        verts = blade.vertices.copy()
        tip = verts[:, 0] > 0
        verts[tip, 1] *= 0.3
        blade.vertices = verts
    return [*parts, blade]


def utensil(rng: Rng, w: float, d: float, h: float) -> Parts:
    handle = w * rng.uniform(0.55, 0.7)
    parts = [rod((-w / 2, 0, h / 2), (-w / 2 + handle, 0, h / 2), min(d, h) * 0.2)]
    head = sphere(0.5, (-w / 2 + handle + (w - handle) / 2, 0, h / 2), scale=(w - handle, d, h * 0.6))
    parts.append(head)
    prongs = int(rng.integers(0, 5))
    for y in grid(prongs, d * 0.8) if prongs else []:
        parts.append(rod((w / 2 - 0.03, float(y), h / 2), (w / 2, float(y), h / 2), 0.002))
    return parts


def mug(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Cup, mug, toothbrush holder: a frustum body with zero or one handle."""
    r = d / 2
    parts = [frustum(r * rng.uniform(0.75, 1.0), r, h, 0.0), cylinder(r * 0.9, 0.005, (0, 0, h - 0.004))]
    if rng.random() < 0.7:
        parts.append(torus(h * 0.28, 0.006, (r + h * 0.12, 0, h * 0.5), axis="y"))
    return parts


def bowl(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    return [frustum(r * rng.uniform(0.35, 0.6), r, h, 0.0, sections=28), torus(r, 0.004, (0, 0, h))]


def plate(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    return [
        cylinder(r * rng.uniform(0.5, 0.7), h * 0.4, (0, 0, h * 0.2), sections=28),
        frustum(r * 0.7, r, h * 0.6, h * 0.4, sections=28),
    ]


def pot(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = d / 2
    parts = [
        cylinder(r, h * 0.85, (0, 0, h * 0.425), sections=24),
        cylinder(r * 1.02, h * 0.05, (0, 0, h * 0.9)),
    ]
    for sx in (-1, 1):
        parts.append(torus(0.02, 0.006, (sx * (r + 0.02), 0, h * 0.75), axis="y"))
    if rng.random() < 0.5:
        parts.append(sphere(0.012, (0, 0, h * 0.97)))
    return parts


def pan(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = d / 2
    return [
        frustum(r * 0.85, r, h, 0.0, (-w / 2 + r, 0), sections=24),
        rod((-w / 2 + 2 * r, 0, h * 0.7), (w / 2, 0, h * rng.uniform(0.7, 1.0)), 0.012),
    ]


def bottle(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    body = h * rng.uniform(0.55, 0.75)
    neck = r * rng.uniform(0.25, 0.5)
    return [
        cylinder(r, body, (0, 0, body / 2)),
        frustum(r, neck, (h - body) * 0.5, body),
        cylinder(neck, (h - body) * 0.5, (0, 0, body + (h - body) * 0.75)),
    ]


def spray_bottle(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = d / 2
    body = h * 0.65
    return [
        cylinder(r, body, (0, 0, body / 2)),
        box_on(0, 0, body, (r, r, h * 0.2)),
        box_on(w / 2 - w * 0.25, 0, h * 0.85, (w * 0.5, r * 0.8, h * 0.15)),
        rod((w * 0.1, 0, h * 0.8), (w * 0.15, 0, h * 0.7), 0.005),
    ]


def shaker(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    return [
        frustum(r * rng.uniform(0.8, 1.0), r, h * 0.75, 0.0),
        sphere(r, (0, 0, h * 0.75), scale=(1, 1, h * 0.25 / r)),
    ]


def soap_bar(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Soap bars, sponges and cloths: a soft slab, sometimes two-layered."""
    if rng.random() < 0.5:
        return [sphere(0.5, (0, 0, h / 2), scale=(w, d, h))]
    return [box_on(0, 0, 0, (w, d, h * 0.6)), box_on(0, 0, h * 0.6, (w * 0.95, d * 0.95, h * 0.4))]


def roll(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Toilet paper and paper towel rolls alike: a tube standing up."""
    r = min(w, d) / 2
    return [torus(r * 0.7, r * 0.3, (0, 0, z)) for z in np.linspace(r * 0.3, h - r * 0.3, max(2, int(h / (r * 0.5))))]


def towel(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Hand towels and bath towels alike: a folded stack."""
    folds = int(rng.integers(2, 5))
    return [box_on(0, 0, h * k / folds, (w * (1 - 0.03 * k), d, h / folds * 0.95)) for k in range(folds)]


def brush(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    return [
        cylinder(r, h * 0.25, (0, 0, h * 0.125)),
        rod((0, 0, h * 0.25), (0, 0, h), 0.012),
        sphere(0.02, (0, 0, h)),
    ]


def plunger(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    return [frustum(r, r * 0.6, h * 0.18, 0.0), rod((0, 0, h * 0.18), (0, 0, h), 0.012)]


def candle(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    parts = [
        cylinder(r * rng.uniform(0.6, 1.0), h * 0.9, (0, 0, h * 0.45)),
        rod((0, 0, h * 0.9), (0, 0, h), 0.002),
    ]
    if rng.random() < 0.5:  # holder dish
        parts.append(cylinder(r, 0.01, (0, 0, 0.005)))
    return parts


def remote(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Remotes, phones and cards: a slab with rows of buttons."""
    parts = [box_on(0, 0, 0, (w, d, h * 0.8))]
    rows = int(rng.integers(0, 6))
    for y in grid(rows, d * 0.7) if rows else []:
        parts.append(box_on(0, float(y), h * 0.8, (w * 0.6, d * 0.5 / rows, h * 0.2)))
    return parts


def mouse(rng: Rng, w: float, d: float, h: float) -> Parts:
    return [sphere(0.5, (0, 0, h / 2), scale=(w, d, h)), box((0, d * 0.25, h * 0.9), (0.003, d * 0.3, 0.004))]


def keyboard(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, 0, 0, (w, d, h * 0.5))]
    for y in grid(int(rng.integers(4, 7)), d * 0.85):
        parts.append(box_on(0, float(y), h * 0.5, (w * 0.9, d * 0.1, h * 0.5)))
    return parts


def clock(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, h) / 2
    face = cylinder(r, d * 0.6, (0, 0, h / 2), axis="y") if rng.random() < 0.6 else box_on(0, 0, 0, (w, d * 0.6, h))
    return [
        face,
        box((0, d * 0.35, h / 2 + r * 0.25), (0.01, 0.005, r * 0.5)),
        box((r * 0.2, d * 0.35, h / 2), (r * 0.4, 0.005, 0.01)),
    ]


def book(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Books and notebooks alike: covers around a page block."""
    cover = min(0.004, h * 0.2)
    return [
        box_on(0, 0, 0, (w, d, cover)),
        box_on(0, 0, h - cover, (w, d, cover)),
        box_on(0.003, 0, cover, (w - 0.006, d * 0.98, h - 2 * cover)),
        box_on(-w / 2 + cover / 2, 0, 0, (cover, d, h)),
    ]


def newspaper(rng: Rng, w: float, d: float, h: float) -> Parts:
    folds = int(rng.integers(1, 4))
    return [box_on(0, 0, h * k / folds, (w, d * (1 - 0.05 * k), h / folds)) for k in range(folds)]


def pen(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Pens and pencils alike: a rod with a conical tip."""
    r = min(d, h) / 2
    body = rod((-w / 2, 0, r), (w / 2 - w * 0.1, 0, r), r, sections=6 if rng.random() < 0.5 else 14)
    tip = frustum(r, 0.0005, w * 0.1, 0.0)
    tip.apply_transform(np.array([[0, 0, 1, w / 2 - w * 0.1], [0, 1, 0, 0], [-1, 0, 0, r], [0, 0, 0, 1]], dtype=float))
    return [body, tip]


def keys(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [torus(min(w, d) * 0.2, 0.002, (-w * 0.3, 0, h / 2))]
    for k in range(int(rng.integers(1, 4))):
        parts.append(box_on(w * 0.1, d * (k - 1) * 0.25, 0, (w * 0.6, d * 0.15, h * 0.3)))
    return parts


def watch(rng: Rng, w: float, d: float, h: float) -> Parts:
    return [torus(w * 0.4, w * 0.08, (0, 0, h / 2)), cylinder(w * 0.3, h, (0, 0, h / 2))]


def box_family(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [box_on(0, 0, 0, (w, d, h * 0.9))]
    if rng.random() < 0.5:  # lid
        parts.append(box_on(0, 0, h * 0.9, (w * 1.02, d * 1.02, h * 0.1)))
    else:
        parts.append(box_on(0, 0, h * 0.9, (w * 0.4, d * 0.15, h * 0.1)))
    return parts


def vase(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    z, parts = 0.0, []
    segs = int(rng.integers(2, 5))
    radii = rng.uniform(0.3, 1.0, segs + 1) * r
    for k in range(segs):
        parts.append(frustum(radii[k], radii[k + 1], h / segs, z))
        z += h / segs
    return parts


def statue(rng: Rng, w: float, d: float, h: float) -> Parts:
    """Statues, teddy bears, art stands: a plinth and stacked blobs."""
    parts = [box_on(0, 0, 0, (w * 0.8, d * 0.8, h * 0.1))]
    blobs = int(rng.integers(2, 5))
    for k in range(blobs):
        zc = h * (0.1 + 0.9 * (k + 0.5) / blobs)
        parts.append(
            sphere(0.5, (0, 0, zc), scale=(w * rng.uniform(0.4, 0.9), d * rng.uniform(0.4, 0.9), h * 0.9 / blobs))
        )
    return parts


def ball(rng: Rng, w: float, d: float, h: float) -> Parts:
    parts = [sphere(w / 2, (0, 0, h / 2), subdivisions=3)]
    if rng.random() < 0.5:
        parts.append(torus(w / 2, 0.003, (0, 0, h / 2), axis="x"))
    return parts


def pillow(rng: Rng, w: float, d: float, h: float) -> Parts:
    return [sphere(0.5, (0, 0, h / 2), scale=(w, d, h), subdivisions=2)] + (
        [box_on(0, 0, h * 0.3, (w * 1.02, d * 1.02, h * 0.4))] if rng.random() < 0.4 else []
    )


def plant(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    pot_h = h * rng.uniform(0.2, 0.4)
    parts = [frustum(r * 0.6, r * 0.8, pot_h, 0.0)]
    for _ in range(int(rng.integers(3, 8))):
        top = (rng.uniform(-r, r) * 0.7, rng.uniform(-r, r) * 0.7, rng.uniform(pot_h + 0.1, h - 0.05))
        parts.append(rod((0, 0, pot_h), top, 0.006))
        parts.append(sphere(0.5, top, scale=(r * 0.6, r * 0.6, 0.1), subdivisions=1))
    return parts


def dumbbell(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(d, h) / 2
    return [rod((-w / 2, 0, r), (w / 2, 0, r), 0.015)] + [
        cylinder(r, w * 0.15, (sx * w * 0.4, 0, r), axis="x") for sx in (-1, 1)
    ]


def bat(rng: Rng, w: float, d: float, h: float) -> Parts:
    body = frustum(0.012, min(d, h) / 2, w, 0.0)
    body.apply_transform(np.array([[0, 0, 1, -w / 2], [0, 1, 0, 0], [-1, 0, 0, h / 2], [0, 0, 0, 1]], dtype=float))
    return [body]


def racket(rng: Rng, w: float, d: float, h: float) -> Parts:
    head = torus(d / 2 * 0.9, h / 3, (w / 2 - d / 2, 0, h / 2))
    head.apply_scale([rng.uniform(1.1, 1.3), 1, 1])
    return [head, rod((-w / 2, 0, h / 2), (w / 2 - d, 0, h / 2), h / 3)]


def globe(rng: Rng, w: float, d: float, h: float) -> Parts:
    r = min(w, d) / 2
    return [
        cylinder(r * 0.5, 0.02, (0, 0, 0.01)),
        rod((0, 0, 0.02), (0, 0, h - 2 * r), 0.01),
        sphere(r, (0, 0, h - r), subdivisions=3),
        torus(r * 1.05, 0.004, (0, 0, h - r), axis="x"),
    ]
