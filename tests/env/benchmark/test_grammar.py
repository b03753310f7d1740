"""The grammar table is the single source of ground truth; categories and look-alikes."""

from __future__ import annotations

from collections import defaultdict

from services.env.benchmark.categories import CATEGORIES, VARIANTS_PER_CATEGORY, all_variant_ids, by_name
from services.env.benchmark.grammar import GRAMMAR
from services.env.benchmark.grammar import by_name as rows
from services.env.benchmark.scene import Scene
from services.env.benchmark.states import STATES


def test_grammar_size_and_kinds() -> None:
    assert len(GRAMMAR) >= 48
    assert sum(r.kind == "one_to_one" for r in GRAMMAR) >= 19
    assert sum(r.kind == "many_to_many" for r in GRAMMAR) >= 29
    assert sum(r.is_self for r in GRAMMAR) >= 11
    assert all(r.kind == "one_to_one" for r in GRAMMAR if r.is_self)
    assert len(rows()) == len(GRAMMAR)
    assert all(r.effect.state in STATES for r in GRAMMAR)


def test_categories_and_variants() -> None:
    names = by_name()
    assert len(CATEGORIES) >= 120
    assert all(r.trigger in names and r.responder in names for r in GRAMMAR)
    assert len(all_variant_ids()) >= 2000 and VARIANTS_PER_CATEGORY >= 8


def test_look_alikes_share_family_and_size() -> None:
    names = by_name()
    for group in (
        ("Knife", "ButterKnife"),
        ("LightSwitch", "Outlet"),
        ("HandTowelHolder", "TowelHolder", "ToiletPaperHanger"),
        ("HandTowel", "Towel"),
        ("ToiletPaper", "PaperTowelRoll"),
        ("Pen", "Pencil"),
        ("Book", "Notebook"),
    ):
        assert len({(names[c].family, names[c].size) for c in group}) == 1, group
    responders = defaultdict(set)
    for r in GRAMMAR:
        responders[r.trigger].add(r.responder)
    assert responders["Knife"] != responders["ButterKnife"]


def _holds(scene: Scene, holder: int, held: int) -> bool:
    obj, by = scene.objects[held], scene.objects[holder]
    if obj.mount != "held":
        return False
    return obj.support == holder or (by.category == "Faucet" and obj.support == by.support)


def test_contact_rows_exist_in_scenes(scenes: list[Scene]) -> None:
    contact = [r for s in scenes for r in s.relations if rows()[r.type].by_contact]
    assert contact  # the kitchen sample holds food in its fridge or a pan on a burner


def test_scene_relations_are_grammar_instances(scenes: list[Scene]) -> None:
    table = rows()
    for scene in scenes:
        cats = [o.category for o in scene.objects]
        seen = set()
        for rel in scene.relations:
            row = table[rel.type]
            assert (cats[rel.trigger], cats[rel.responder]) == (row.trigger, row.responder)
            assert (rel.trigger == rel.responder) == row.is_self
            seen.add((rel.trigger, rel.responder, rel.type))
        for row in GRAMMAR:  # many-to-many and self rows are complete; one-to-one binary rows are matchings
            t_ids = [i for i, c in enumerate(cats) if c == row.trigger]
            r_ids = [i for i, c in enumerate(cats) if c == row.responder]
            if row.is_self:
                assert all((i, i, row.name) in seen for i in t_ids)
            elif row.by_contact:  # exactly what the trigger holds (a faucet: what stands in its sink)
                held = {(i, j) for i in t_ids for j in r_ids if _holds(scene, i, j)}
                assert {(t, r) for t, r, ty in seen if ty == row.name} == held
            elif row.kind == "many_to_many":
                assert all((i, j, row.name) in seen for i in t_ids for j in r_ids)
            else:
                pairs = [(t, r) for t, r, ty in seen if ty == row.name]
                assert len({t for t, _ in pairs}) == len(pairs) == len({r for _, r in pairs})


def test_states_come_from_the_grammar(scenes: list[Scene]) -> None:
    for scene in scenes:
        for obj in scene.objects:
            assert set(obj.initial_state) == {s for s, _ in by_name()[obj.category].states}
