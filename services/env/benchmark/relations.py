"""Instantiate the grammar in a laid-out room: the only place scene relations are created.

One-to-one rows come from the layout's bindings (room logic decides which instance drives which);
self rows apply to every instance of their category; many-to-many rows join every trigger
instance to every responder instance, except contact rows, which join a holder only to what it
holds (the layout's contacts). Every relation is checked against the grammar table.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

from services.env.benchmark.grammar import GRAMMAR, by_name


def instantiate(
    categories: Sequence[str], bindings: Sequence[tuple[int, int]], contacts: Sequence[tuple[int, int]] = ()
) -> list[tuple[int, int, str]]:
    """(trigger, responder, grammar row name) triples, sorted, without duplicates."""
    table = by_name()
    found: set[tuple[int, int, str]] = set()
    for t, r in bindings:
        row = table[f"{categories[t]}->{categories[r]}"]  # KeyError: a binding outside the grammar
        assert row.kind == "one_to_one" and not row.is_self
        found.add((t, r, row.name))
    for t, r in contacts:  # a contact with no grammar row (a bowl in the fridge) relates nothing
        held = table.get(f"{categories[t]}->{categories[r]}")
        if held is not None and held.by_contact:
            found.add((t, r, held.name))
    where: dict[str, list[int]] = defaultdict(list)
    for i, c in enumerate(categories):
        where[c].append(i)
    for row in GRAMMAR:
        if row.is_self:
            found.update((i, i, row.name) for i in where[row.trigger])
        elif row.kind == "many_to_many" and not row.by_contact:
            found.update((i, j, row.name) for i in where[row.trigger] for j in where[row.responder])
    return sorted(found)
