"""Shortcuts a learner could take instead of recognising shapes and interacting, measured.

Each figure says how well one cheap cue alone predicts something the benchmark means to be hard:
the height of a wall plate (LightSwitch vs Outlet), an object's scale (which variant it is), and
byte-identical point clouds (memorising instances). They are reported, never used to build scenes.
"""

from __future__ import annotations

import hashlib
from collections import defaultdict
from collections.abc import Iterable

import numpy as np

from services.env.benchmark.categories import variant_seen_in_training
from services.env.benchmark.scene import Scene
from services.env.benchmark.stats import SceneFigures


def height_separability(scenes: Iterable[SceneFigures], a: str = "LightSwitch", b: str = "Outlet") -> float:
    """Best balanced accuracy of one height threshold telling category a from b (0.5: height says
    nothing, 1: height alone separates them)."""
    za: list[float] = []
    zb: list[float] = []
    for s in scenes:
        for c, z in zip(s.categories, s.centres[:, 2], strict=True):
            if c in (a, b):
                (za if c == a else zb).append(float(z))
    if not za or not zb:
        return float("nan")
    xa, xb = np.sort(za), np.sort(zb)
    cuts = np.concatenate([xa, xb])
    below_a = np.searchsorted(xa, cuts, side="right") / len(xa)
    below_b = np.searchsorted(xb, cuts, side="right") / len(xb)
    balanced = 0.5 * (below_a + 1 - below_b)  # a below the cut, b above; or the other way round
    return float(np.max(np.maximum(balanced, 1 - balanced)))


def scale_identifies_variant(scenes: Iterable[SceneFigures]) -> tuple[float, float]:
    """(accuracy, chance) of naming a test object's variant from its scale alone: the training
    variant of its category with the nearest mean training scale; over test objects of seen variants."""
    train: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    test: list[tuple[str, str, float]] = []
    for s in scenes:
        if s.scales is None or s.split not in ("train", "test"):
            continue
        for c, v, sc in zip(s.categories, s.variants, s.scales, strict=True):
            if s.split == "train":
                train[c][v].append(float(sc))
            elif variant_seen_in_training(v):
                test.append((c, v, float(sc)))
    hits, chance = [], []
    for c, v, sc in test:
        means = {var: float(np.mean(x)) for var, x in train[c].items()}
        if len(means) < 2:
            continue
        hits.append(min(means, key=lambda var: abs(means[var] - sc)) == v)
        chance.append(1 / len(means))
    return (float(np.mean(hits)), float(np.mean(chance))) if hits else (float("nan"), float("nan"))


def identical_clouds(scenes: Iterable[Scene]) -> tuple[int, int]:
    """(objects whose cloud is byte-identical to another object's anywhere in the benchmark, objects)."""
    count: dict[bytes, int] = defaultdict(int)
    total = 0
    for scene in scenes:
        for cloud in scene.points:
            count[hashlib.blake2b(np.ascontiguousarray(cloud).tobytes(), digest_size=16).digest()] += 1
            total += 1
    return sum(n for n in count.values() if n > 1), total
