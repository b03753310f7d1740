"""Statistics against the paper's table (+-15 %), relation types reachable, distances."""

from __future__ import annotations

import multiprocessing
import os
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from functools import cache

import numpy as np
import pytest

from services.env.benchmark.grammar import GRAMMAR
from services.env.benchmark.stats import FIGURES, GROUPS, PAPER, SceneFigures, layout_figures, summarise
from services.env.benchmark.store import BenchmarkStore, benchmark_definition
from tests.env.benchmark.conftest import SAMPLE_IDS

TOLERANCE = 0.15


@cache
def _all_layouts() -> dict[tuple[str, str, int], SceneFigures]:
    """Every scene's layout figures, composed once for the tests below on two processes: a scene's figures
    are a pure function of (room type, split, index), and the full statistics need all 1,260."""
    keys = list(benchmark_definition())
    workers = min(2, os.cpu_count() or 1)
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        figures = pool.map(layout_figures, *zip(*keys, strict=True), chunksize=16)
        return dict(zip(keys, figures, strict=True))


def _layout(room_type: str, split: str, index: int) -> SceneFigures:
    return _all_layouts()[(room_type, split, index)]


def _sample(per_group: int) -> list[SceneFigures]:
    taken: Counter[str] = Counter()
    out = []
    for rt, split, index in benchmark_definition():
        key = "ood" if split == "ood" else rt
        if split == "ood" or (split == "train" and taken[key] < per_group):  # every OOD scene
            taken[key] += 1
            out.append(_layout(rt, split, index))
    return out


def _check(stats: dict[str, object], categories: bool) -> list[str]:
    bad = []
    for group in GROUPS:
        ours = stats[group]
        assert isinstance(ours, dict)
        for f in FIGURES if categories else FIGURES[:3]:
            if abs(ours[f] - PAPER[group][f]) > TOLERANCE * PAPER[group][f]:
                bad.append(f"{group} {f}: {ours[f]:.1f} vs paper {PAPER[group][f]}")
    return bad


def test_sample_statistics_match_the_paper() -> None:
    stats = summarise(_sample(80))  # 80 train scenes per room type (fewer are too noisy), all 60 OOD scenes
    assert not _check(stats, categories=False)
    assert 0.40 <= float(stats["share_relations_within_0_5m"]) <= 0.65  # type: ignore[arg-type]


def test_every_relation_type_is_reachable() -> None:
    seen: Counter[str] = Counter()
    for rt, split, index in benchmark_definition():
        fig = _layout(rt, split, index)
        seen.update(ty for _, _, ty in fig.relations)
        if all(seen[r.name] >= 3 for r in GRAMMAR):
            break
    missing = [r.name for r in GRAMMAR if seen[r.name] < 3]
    assert not missing, missing
    assert len(seen) == len(GRAMMAR)  # nothing outside the grammar


def test_ood_holds_unseen_categories_and_variants() -> None:
    train = _sample(20)
    ood = [f for f in train if f.group == "ood"]
    seen_train = {c for f in train if f.group != "ood" for c in f.categories}
    assert {c for f in ood for c in f.categories} - seen_train


def _sorted_figures(
    fig: SceneFigures,
) -> tuple[list[tuple[str, str]], np.ndarray, list[tuple[str, str, str]], np.ndarray]:
    """A scene's figures up to the order of its objects (a built scene shuffles them): objects (category,
    variant) and their centres, relations (categories, type) and their distances."""
    c = fig.centres.astype(np.float64)
    objects = sorted(range(len(c)), key=lambda i: (fig.categories[i], fig.variants[i], *np.round(c[i], 2)))
    distance = {rel: float(np.linalg.norm(c[rel[0]] - c[rel[1]])) for rel in fig.relations}
    relations = sorted(
        fig.relations, key=lambda rel: (fig.categories[rel[0]], fig.categories[rel[1]], rel[2], distance[rel])
    )
    return (
        [(fig.categories[i], fig.variants[i]) for i in objects],
        c[objects],
        [(fig.categories[t], fig.categories[r], ty) for t, r, ty in relations],
        np.array([distance[rel] for rel in relations]),
    )


def test_built_scenes_carry_their_layout_figures(store: BenchmarkStore, scenes: list[object]) -> None:
    """What a built scene file says (objects, relations, distances) is what its layout says: so the
    statistics below, taken from layouts, are the statistics of the scenes env serves."""
    for sid in SAMPLE_IDS:
        built = store.figures(sid)
        laid = layout_figures(*store.parse(sid), store.seed)
        assert built.group == laid.group, sid
        b_objects, b_centres, b_relations, b_distances = _sorted_figures(built)
        l_objects, l_centres, l_relations, l_distances = _sorted_figures(laid)
        assert (b_objects, b_relations) == (l_objects, l_relations), sid
        assert np.allclose(b_centres, l_centres, atol=1e-5) and np.allclose(b_distances, l_distances, atol=1e-5), sid


@pytest.mark.slow
def test_full_benchmark_statistics() -> None:
    """Every scene of the benchmark (its layout; the test above ties layouts to built scenes): every
    figure, categories included, within 15 %."""
    stats = summarise(_layout(rt, split, index) for rt, split, index in benchmark_definition())
    assert not _check(stats, categories=True)
    assert 0.40 <= float(stats["share_relations_within_0_5m"]) <= 0.65  # type: ignore[arg-type]
