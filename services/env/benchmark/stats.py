"""Benchmark statistics, side by side with the paper's Table "data statistics".

Figures per group (each room type over train + test, and the out-of-distribution split as one
group): scenes, mean objects / interactive objects (in any relation) / relations per scene, and the
number of distinct categories; plus grammar counts and the share of relations under 0.5 m; and per
room type, what its test split takes: unseen geometry, relation kinds, the two oracles (oracles.py).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from services.env.benchmark.categories import CATEGORIES, VARIANTS_PER_CATEGORY, variant_seen_in_training
from services.env.benchmark.grammar import GRAMMAR
from services.env.benchmark.grammar import by_name as rows_by_name
from services.env.benchmark.oracles import oracle_f1
from services.env.benchmark.scene import ROOM_TYPES, Scene

# per scene means from the paper (docs/reference.md, The paper's benchmark): objects, interactive, relations
PAPER: dict[str, dict[str, float]] = {
    "kitchen": {
        "scenes": 300,
        "objects_per_scene": 69.6,
        "interactive_per_scene": 13.5,
        "relations_per_scene": 22.6,
        "categories": 63,
    },
    "bathroom": {
        "scenes": 300,
        "objects_per_scene": 36.2,
        "interactive_per_scene": 11.8,
        "relations_per_scene": 12.1,
        "categories": 40,
    },
    "bedroom": {
        "scenes": 300,
        "objects_per_scene": 40.9,
        "interactive_per_scene": 7.5,
        "relations_per_scene": 8.4,
        "categories": 59,
    },
    "living_room": {
        "scenes": 300,
        "objects_per_scene": 42.4,
        "interactive_per_scene": 5.3,
        "relations_per_scene": 6.1,
        "categories": 50,
    },
    "ood": {
        "scenes": 60,
        "objects_per_scene": 51.7,
        "interactive_per_scene": 8.1,
        "relations_per_scene": 9.7,
        "categories": 49,
    },
}
PAPER_SHARE_WITHIN_0_5M = 0.53
GROUPS = (*ROOM_TYPES, "ood")
FIGURES = ("objects_per_scene", "interactive_per_scene", "relations_per_scene", "categories")


@dataclass(frozen=True)
class SceneFigures:
    """What the statistics need of one scene (from a Scene, or from a layout without points)."""

    group: str
    categories: tuple[str, ...]
    relations: tuple[tuple[int, int, str], ...]
    centres: np.ndarray  # [N, 3]
    split: str = "train"
    room_type: str = ""
    variants: tuple[str, ...] = ()
    scales: np.ndarray | None = None  # [N], metres

    @classmethod
    def of(cls, scene: Scene) -> SceneFigures:
        return cls(
            group_of(scene.split, scene.room_type),
            tuple(o.category for o in scene.objects),
            tuple((r.trigger, r.responder, r.type) for r in scene.relations),
            scene.centres,
            scene.split,
            scene.room_type,
            tuple(o.variant for o in scene.objects),
            scene.scales,
        )


def layout_figures(room_type: str, split: str, index: int, seed: int = 0) -> SceneFigures:
    """The same figures from the layout alone (no point clouds): what the statistics depend on."""
    from services.env.benchmark.compose import compose
    from services.env.benchmark.relations import instantiate

    lay, _ = compose(room_type, split, index, seed)
    cats = [it.category for it in lay.items]
    rels = instantiate(cats, lay.bindings, lay.contacts)
    return SceneFigures(
        group_of(split, room_type),
        tuple(cats),
        tuple(rels),
        np.array([it.centre for it in lay.items]),
        split,
        room_type,
        tuple(it.variant for it in lay.items),
        np.array([float(np.linalg.norm(it.ext)) for it in lay.items]),
    )


def group_of(split: str, room_type: str) -> str:
    return "ood" if split == "ood" else room_type


def grammar_counts() -> dict[str, int]:
    return {
        "relation_types": len(GRAMMAR),
        "one_to_one_types": sum(r.kind == "one_to_one" for r in GRAMMAR),
        "many_to_many_types": sum(r.kind == "many_to_many" for r in GRAMMAR),
        "self_types": sum(r.is_self for r in GRAMMAR),
        "binary_types": sum(not r.is_self for r in GRAMMAR),
    }


def summarise(scenes: Iterable[SceneFigures]) -> dict[str, object]:
    per: dict[str, list[SceneFigures]] = {g: [] for g in GROUPS}
    for s in scenes:
        per[s.group].append(s)
    out: dict[str, object] = {}
    near = total = 0
    seen_types: set[str] = set()
    seen_categories: set[str] = set()
    for group, items in per.items():
        if not items:
            continue
        interactive = [len({t for t, _, _ in s.relations} | {r for _, r, _ in s.relations}) for s in items]
        out[group] = {
            "scenes": len(items),
            "objects_per_scene": float(np.mean([len(s.categories) for s in items])),
            "interactive_per_scene": float(np.mean(interactive)),
            "relations_per_scene": float(np.mean([len(s.relations) for s in items])),
            "categories": len({c for s in items for c in s.categories}),
        }
        for s in items:
            seen_categories.update(s.categories)
            for t, r, ty in s.relations:
                seen_types.add(ty)
                total += 1
                near += bool(np.linalg.norm(s.centres[t] - s.centres[r]) < 0.5)
    out.update(grammar_counts())
    out["relation_types_seen"] = len(seen_types)
    out["categories_total"] = len(CATEGORIES)
    out["categories_seen"] = len(seen_categories)
    out["geometry_variants"] = len(CATEGORIES) * VARIANTS_PER_CATEGORY
    out["share_relations_within_0_5m"] = near / total if total else 0.0
    return out


def held_out_figures(scenes: Iterable[SceneFigures]) -> dict[str, dict[str, float]]:
    """Per room type: on its test split, the share of objects whose variant never occurs in training,
    the one-to-one / many-to-many / self shares of relations and the two oracles' mean per-scene F1
    (oracles.py); over all its scenes (OOD included), how many have no relation."""
    per: dict[str, list[SceneFigures]] = {rt: [] for rt in ROOM_TYPES}
    for s in scenes:
        per[s.room_type].append(s)
    rows = rows_by_name()
    out: dict[str, dict[str, float]] = {}
    for room_type, items in per.items():
        test = [s for s in items if s.split == "test"]
        if not test:
            continue
        variants = [v for s in test for v in s.variants]
        kinds = [rows[ty] for s in test for _, _, ty in s.relations]
        oracle = np.array([oracle_f1(s.categories, s.relations) for s in test])
        out[room_type] = {
            "test_scenes": len(test),
            "unseen_variant_share": float(np.mean([not variant_seen_in_training(v) for v in variants])),
            "one_to_one_share": float(np.mean([r.kind == "one_to_one" and not r.is_self for r in kinds])),
            "many_to_many_share": float(np.mean([r.kind == "many_to_many" for r in kinds])),
            "self_share": float(np.mean([r.is_self for r in kinds])),
            "category_oracle_f1": float(oracle[:, 0].mean()),
            "interaction_oracle_f1": float(oracle[:, 1].mean()),
            "scenes_without_relation": sum(not s.relations for s in items),
        }
    return out


def format_held_out_table(figures: dict[str, dict[str, float]]) -> str:
    cols = (
        ("unseen", "unseen_variant_share"),
        ("1-to-1", "one_to_one_share"),
        ("many", "many_to_many_share"),
        ("self", "self_share"),
        ("cat-oracle F1", "category_oracle_f1"),
        ("20%-oracle F1", "interaction_oracle_f1"),
        ("no-relation", "scenes_without_relation"),
    )
    lines = [f"{'test split':<12} " + " ".join(f"{name:>13}" for name, _ in cols)]
    for room_type, fig in figures.items():
        cells = [f"{fig[key]:>13.3f}" if key != "scenes_without_relation" else f"{fig[key]:>13d}" for _, key in cols]
        lines.append(f"{room_type:<12} " + " ".join(cells))
    return "\n".join(lines)


def format_table(stats: dict[str, object]) -> str:
    """Ours next to the paper's figures, one row per group."""
    head = f"{'group':<12} {'scenes':>7} " + " ".join(f"{f.split('_')[0]:>16}" for f in FIGURES)
    lines = [head, " " * 21 + " ".join(f"{'ours / paper':>16}" for _ in FIGURES)]
    for group in GROUPS:
        ours = stats.get(group)
        if not isinstance(ours, dict):
            continue
        cells = [f"{ours[f]:>7.1f} / {PAPER[group][f]:<6.1f}" for f in FIGURES]
        lines.append(f"{group:<12} {ours['scenes']:>7} " + " ".join(f"{c:>16}" for c in cells))
    lines.append("")
    for key in (
        "relation_types",
        "one_to_one_types",
        "many_to_many_types",
        "self_types",
        "binary_types",
        "relation_types_seen",
        "categories_total",
        "categories_seen",
        "geometry_variants",
    ):
        lines.append(f"{key:<28} {stats[key]}")
    share = float(stats["share_relations_within_0_5m"])  # type: ignore[arg-type]
    lines.append(f"{'share_relations_within_0_5m':<28} {share:.3f}  (paper {PAPER_SHARE_WITHIN_0_5M})")
    return "\n".join(lines)
