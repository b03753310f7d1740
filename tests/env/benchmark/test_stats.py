"""Statistics against the paper's table (+-15 %), relation types reachable, distances."""

from __future__ import annotations

import os
from collections import Counter
from functools import cache
from pathlib import Path

import pytest

from services.env.benchmark.grammar import GRAMMAR
from services.env.benchmark.stats import FIGURES, GROUPS, PAPER, SceneFigures, layout_figures, summarise
from services.env.benchmark.store import BenchmarkStore, benchmark_definition

TOLERANCE = 0.15
# A scene's layout figures are a pure function of (room type, split, index): the tests below share the
# ones they have in common (the reachability scan starts with the scenes the samples took) instead of
# composing them again.
_layout = cache(layout_figures)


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


@pytest.mark.slow
def test_full_benchmark_statistics(data_dir: Path) -> None:
    """Builds the whole benchmark (about 2 min on 2 cores, reused from $IFR_DATA_DIR when set):
    every figure, categories included, within 15 %. Built in the run's shared cache (tests/conftest.py),
    so the services started by later tests find their scenes built, and this build skips the scenes
    earlier tests built (the same code builds them on first use)."""
    store = BenchmarkStore(os.environ.get("IFR_DATA_DIR") or data_dir)
    store.generate(workers=2)
    stats = summarise(store.figures(s.scene_id) for s in store.list_scenes())
    assert not _check(stats, categories=True)
    assert 0.40 <= float(stats["share_relations_within_0_5m"]) <= 0.65  # type: ignore[arg-type]
    assert stats["relation_types_seen"] == len(GRAMMAR)
