"""THE relation grammar: one declarative table, the single source of ground truth for relations.

Each row says which trigger category acts on which responder category, whether the binding is
one-to-one (the layout binds each trigger instance to one responder by room logic) or
many-to-many (every trigger instance of the scene acts on every responder instance), and the
state effect. Many-to-many rows marked `by_contact` hold only where the trigger holds the
responder (food in the fridge, a pan on a burner, a dish in the sink under a faucet, a towel on
its bar): there the layout, not the category, decides. Layout, dynamics, statistics and tests
all read this table; nothing else defines relations.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Literal

from services.env.benchmark.states import (
    CHILL,
    CLEAN,
    COOK,
    EMPTY,
    FILL,
    HANG,
    HEAT,
    OPEN,
    SLICE,
    TOGGLE,
    WRITE,
    Effect,
)

Kind = Literal["one_to_one", "many_to_many"]


@dataclass(frozen=True)
class RelationType:
    trigger: str
    responder: str
    kind: Kind
    effect: Effect
    by_contact: bool = False  # many-to-many only where the trigger holds the responder

    @property
    def name(self) -> str:
        return f"{self.trigger}->{self.responder}"

    @property
    def is_self(self) -> bool:
        return self.trigger == self.responder


O2O: Kind = "one_to_one"
M2M: Kind = "many_to_many"
_FOODS = ("Bread", "Potato", "Egg", "Tomato", "Apple")

# fmt: off
GRAMMAR: tuple[RelationType, ...] = (
    # self relations (one-to-one with itself): a button, lid, door or pull chain of the object acts on it
    RelationType("CoffeeMachine", "CoffeeMachine", O2O, TOGGLE),
    RelationType("Faucet", "Faucet", O2O, TOGGLE),
    RelationType("GarbageCan", "GarbageCan", O2O, OPEN),
    RelationType("Safe", "Safe", O2O, OPEN),
    RelationType("Candle", "Candle", O2O, TOGGLE),
    RelationType("Microwave", "Microwave", O2O, OPEN),
    RelationType("Toaster", "Toaster", O2O, TOGGLE),
    RelationType("DeskLamp", "DeskLamp", O2O, TOGGLE),
    RelationType("SprayBottle", "SprayBottle", O2O, TOGGLE),
    RelationType("WashingMachine", "WashingMachine", O2O, TOGGLE),
    RelationType("Laptop", "Laptop", O2O, OPEN),
    RelationType("Kettle", "Kettle", O2O, TOGGLE),
    RelationType("Dishwasher", "Dishwasher", O2O, OPEN),
    RelationType("AlarmClock", "AlarmClock", O2O, TOGGLE),
    RelationType("Fridge", "Fridge", O2O, OPEN),
    RelationType("Toilet", "Toilet", O2O, OPEN),
    RelationType("Television", "Television", O2O, TOGGLE),
    RelationType("FloorLamp", "FloorLamp", O2O, TOGGLE),
    RelationType("CeilingFan", "CeilingFan", O2O, TOGGLE),
    # one-to-one between two objects, bound by room logic in layout.py
    RelationType("RemoteControl", "Television", O2O, TOGGLE),
    RelationType("LightSwitch", "CeilingLamp", O2O, TOGGLE),
    RelationType("LightSwitch", "CeilingFan", O2O, TOGGLE),
    RelationType("LightSwitch", "FloorLamp", O2O, TOGGLE),
    RelationType("LightSwitch", "WallLamp", O2O, TOGGLE),
    RelationType("LightSwitch", "ExhaustFan", O2O, TOGGLE),
    RelationType("LightSwitch", "Blinds", O2O, OPEN),
    RelationType("StoveKnob", "StoveBurner", O2O, TOGGLE),
    RelationType("Mouse", "Laptop", O2O, TOGGLE),
    RelationType("Thermostat", "AirConditioner", O2O, TOGGLE),
    RelationType("ShowerHandle", "ShowerHead", O2O, TOGGLE),
    # many-to-many: every instance of the trigger acts on every instance of the responder
    *(RelationType("Microwave", food, M2M, COOK, True) for food in _FOODS),  # what is inside it
    *(RelationType("Fridge", food, M2M, CHILL, True) for food in _FOODS),
    *(RelationType("Knife", food, M2M, SLICE) for food in ("Bread", "Potato", "Apple", "Tomato")),
    RelationType("ButterKnife", "Bread", M2M, SLICE),
    RelationType("ButterKnife", "Potato", M2M, SLICE),
    RelationType("Toaster", "Bread", M2M, COOK),
    RelationType("Pan", "Egg", M2M, COOK, True),  # what lies in the pan
    RelationType("Pan", "Potato", M2M, COOK, True),
    RelationType("Pot", "Potato", M2M, COOK, True),
    RelationType("Pot", "Egg", M2M, COOK, True),
    RelationType("StoveBurner", "Pan", M2M, HEAT, True),  # the pan standing on the burner
    RelationType("StoveBurner", "Pot", M2M, HEAT, True),
    *(RelationType("Faucet", dish, M2M, FILL, True) for dish in ("Pot", "Bowl", "Cup", "Mug")),  # in its sink
    RelationType("CoffeeMachine", "Mug", M2M, FILL),
    RelationType("DishSponge", "Plate", M2M, CLEAN),
    RelationType("DishSponge", "Bowl", M2M, CLEAN),
    RelationType("Pen", "Book", M2M, WRITE),
    RelationType("Pen", "Newspaper", M2M, WRITE),
    RelationType("Pencil", "Book", M2M, WRITE),
    RelationType("Pencil", "Newspaper", M2M, WRITE),
    RelationType("CellPhone", "FloorLamp", M2M, TOGGLE),
    RelationType("VacuumCleaner", "Floor", M2M, CLEAN),
    RelationType("ScrubBrush", "Toilet", M2M, CLEAN),
    RelationType("Plunger", "Toilet", M2M, EMPTY),
    RelationType("ToiletPaperHanger", "ToiletPaper", M2M, HANG, True),  # what hangs on it
    RelationType("HandTowelHolder", "HandTowel", M2M, HANG, True),
    RelationType("TowelHolder", "Towel", M2M, HANG, True),
    RelationType("SprayBottle", "Mirror", M2M, CLEAN),
    RelationType("Cloth", "Mirror", M2M, CLEAN),
)
# fmt: on


@cache
def by_name() -> dict[str, RelationType]:
    table = {row.name: row for row in GRAMMAR}
    assert len(table) == len(GRAMMAR), "duplicate grammar row"
    return table


@cache
def rows_from(trigger: str) -> tuple[RelationType, ...]:
    return tuple(row for row in GRAMMAR if row.trigger == trigger)


@cache
def category_states(category: str) -> tuple[tuple[str, bool | None], ...]:
    """States a category has because of the grammar, each with the initial value its effect needs."""
    found: dict[str, bool | None] = {}
    for row in GRAMMAR:
        if row.responder == category:
            found[row.effect.state] = row.effect.initial_value()
    return tuple(sorted(found.items()))


def trigger_categories() -> set[str]:
    return {row.trigger for row in GRAMMAR}


def responder_categories() -> set[str]:
    return {row.responder for row in GRAMMAR}
