"""The object categories: which mesh family builds each one, its size range, and how it is mounted.

Look-alikes share a family AND a size range on purpose (Knife/ButterKnife, every wall switch,
the three holders, the two towels), so geometry alone cannot tell them apart. The states a
category has come from the grammar (plus a few static ones listed here); never add relations here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from services.env.benchmark.grammar import category_states

Range = tuple[float, float]
Size = tuple[Range, Range, Range]  # width (x), depth (y), height (z) in metres

VARIANTS_PER_CATEGORY = 16
IN_DISTRIBUTION_VARIANTS = 12  # variants 12..15 appear only in the out-of-distribution split
TRAIN_VARIANTS = 8  # variants 0..7 in train scenes; 8..11 only in test scenes (held-out geometry)


@dataclass(frozen=True)
class Category:
    name: str
    family: str
    mount: str  # "floor" | "surface" | "wall" | "ceiling" | "part" | "shell"
    size: Size
    levels: tuple[float, ...] = ()  # heights (fractions of h) of surfaces other objects rest on
    on: tuple[str, ...] = ()  # preferred supports for surface objects
    static_states: dict[str, bool] = field(default_factory=dict)  # states no relation changes
    ood_only: bool = False

    @property
    def states(self) -> tuple[tuple[str, bool | None], ...]:
        dynamic = category_states(self.name)
        names = {s for s, _ in dynamic}
        extra = tuple((s, v) for s, v in sorted(self.static_states.items()) if s not in names)
        return dynamic + extra


def _s(w: Range, d: Range, h: Range) -> Size:
    return (w, d, h)


_KITCHEN_SURF = ("CounterTop", "KitchenIsland", "DiningTable")
_SMALL_SURF = ("CoffeeTable", "SideTable", "Nightstand", "Desk", "Dresser", "TVStand", "DiningTable")
_TOWEL_SURF = ("Vanity", "Bathtub", "WashingMachine", "Toilet")
_SWITCH = _s((0.07, 0.09), (0.01, 0.02), (0.11, 0.13))
_HOLDER = _s((0.16, 0.6), (0.08, 0.12), (0.06, 0.14))
_TOWEL = _s((0.25, 0.45), (0.15, 0.3), (0.03, 0.08))  # folded
_KNIFE = _s((0.2, 0.3), (0.02, 0.03), (0.015, 0.025))
_PEN = _s((0.13, 0.17), (0.008, 0.012), (0.008, 0.012))
_ROLL = _s((0.1, 0.13), (0.1, 0.13), (0.1, 0.26))
_BOOK = _s((0.14, 0.24), (0.2, 0.3), (0.01, 0.05))
_FRUIT = _s((0.06, 0.09), (0.06, 0.09), (0.05, 0.09))
_MUG = _s((0.08, 0.12), (0.07, 0.09), (0.08, 0.11))
_BOTTLE = _s((0.06, 0.09), (0.06, 0.09), (0.18, 0.32))
_SMALL = _s((0.05, 0.1), (0.03, 0.07), (0.02, 0.05))

# fmt: off
CATEGORIES: tuple[Category, ...] = (
    # room shell
    Category("Floor", "floor", "shell", _s((1.0, 1.0), (1.0, 1.6), (0.01, 0.01))),
    Category("Door", "door", "wall", _s((0.8, 0.95), (0.04, 0.06), (2.0, 2.1)), static_states={"isOpen": False}),
    Category("Window", "window", "wall", _s((0.8, 1.6), (0.06, 0.1), (0.9, 1.3))),
    # wall controls and fixtures (LightSwitch and Outlet share one family and size on purpose)
    Category("LightSwitch", "wall_plate", "wall", _SWITCH, static_states={"isToggled": False}),
    Category("Outlet", "wall_plate", "wall", _SWITCH),
    Category("Thermostat", "thermostat", "wall", _s((0.08, 0.12), (0.02, 0.03), (0.08, 0.12))),
    Category("AirConditioner", "air_conditioner", "wall", _s((0.7, 1.0), (0.18, 0.25), (0.25, 0.32))),
    Category("Painting", "frame", "wall", _s((0.4, 1.2), (0.02, 0.05), (0.3, 0.9))),
    Category("Poster", "frame", "wall", _s((0.4, 0.7), (0.01, 0.02), (0.5, 0.9))),
    Category("Mirror", "frame", "wall", _s((0.4, 0.9), (0.02, 0.04), (0.5, 1.0))),
    Category("Calendar", "frame", "wall", _s((0.25, 0.35), (0.01, 0.02), (0.3, 0.45))),
    Category("Clock", "clock", "wall", _s((0.25, 0.4), (0.04, 0.06), (0.25, 0.4))),
    Category("WallCabinet", "cabinet", "wall", _s((0.6, 1.2), (0.3, 0.36), (0.6, 0.8)), levels=(1.0,)),
    Category("WallShelf", "shelf", "wall", _s((0.5, 0.9), (0.18, 0.25), (0.25, 0.45)), levels=(1.0,)),
    Category("RangeHood", "range_hood", "wall", _s((0.6, 0.9), (0.4, 0.5), (0.3, 0.5))),
    Category("WallLamp", "sconce", "wall", _s((0.12, 0.2), (0.15, 0.25), (0.2, 0.35))),
    Category("ToiletPaperHanger", "holder", "wall", _HOLDER),
    Category("HandTowelHolder", "holder", "wall", _HOLDER),
    Category("TowelHolder", "holder", "wall", _HOLDER),
    Category("ShowerHead", "shower_head", "wall", _s((0.12, 0.25), (0.25, 0.4), (0.12, 0.3))),
    Category("ShowerHandle", "lever", "wall", _s((0.08, 0.14), (0.06, 0.1), (0.08, 0.14))),
    Category("Blinds", "blinds", "wall", _s((0.8, 1.6), (0.04, 0.06), (0.9, 1.3))),
    Category("Curtains", "curtain", "wall", _s((1.0, 2.0), (0.08, 0.12), (1.6, 2.2))),
    Category("ShowerCurtain", "curtain", "wall", _s((1.2, 1.6), (0.06, 0.1), (1.4, 1.6))),
    Category("Television", "tv", "wall", _s((0.8, 1.5), (0.05, 0.1), (0.5, 0.9))),
    # ceiling
    Category("CeilingLamp", "ceiling_lamp", "ceiling", _s((0.3, 0.6), (0.3, 0.6), (0.2, 0.6))),
    Category("CeilingFan", "ceiling_fan", "ceiling", _s((0.9, 1.3), (0.9, 1.3), (0.25, 0.5))),
    Category("ExhaustFan", "grille", "ceiling", _s((0.22, 0.32), (0.22, 0.32), (0.04, 0.08))),
    Category("SmokeDetector", "disc", "ceiling", _s((0.1, 0.15), (0.1, 0.15), (0.03, 0.05))),
    # floor furniture (supports first)
    Category("CounterTop", "cabinet", "floor", _s((0.8, 2.0), (0.6, 0.65), (0.88, 0.92)), levels=(1.0,)),
    Category("KitchenIsland", "cabinet", "floor", _s((1.0, 1.8), (0.8, 1.0), (0.88, 0.92)), levels=(1.0,)),
    Category("Cabinet", "cabinet", "floor", _s((0.4, 1.0), (0.4, 0.6), (0.7, 1.0)), levels=(1.0,)),
    Category("Vanity", "cabinet", "floor", _s((0.8, 1.4), (0.5, 0.6), (0.8, 0.88)), levels=(1.0,)),
    Category("Dresser", "cabinet", "floor", _s((0.8, 1.6), (0.45, 0.55), (0.75, 1.1)), levels=(1.0,)),
    Category("Nightstand", "cabinet", "floor", _s((0.4, 0.6), (0.35, 0.45), (0.5, 0.65)), levels=(1.0,)),
    Category("TVStand", "cabinet", "floor", _s((1.0, 1.8), (0.4, 0.5), (0.45, 0.6)), levels=(1.0,)),
    Category("Wardrobe", "cabinet", "floor", _s((0.8, 1.6), (0.55, 0.62), (1.8, 2.2))),
    Category("Dishwasher", "cabinet", "floor", _s((0.58, 0.6), (0.58, 0.6), (0.82, 0.86))),
    Category("DiningTable", "table", "floor", _s((1.0, 1.8), (0.7, 1.0), (0.72, 0.78)), levels=(1.0,)),
    Category("CoffeeTable", "table", "floor", _s((0.8, 1.3), (0.5, 0.7), (0.35, 0.48)), levels=(1.0,)),
    Category("SideTable", "table", "floor", _s((0.4, 0.6), (0.4, 0.6), (0.5, 0.7)), levels=(1.0,)),
    Category("Desk", "table", "floor", _s((1.0, 1.6), (0.55, 0.75), (0.72, 0.78)), levels=(1.0,)),
    Category("Bookshelf", "shelf", "floor", _s((0.6, 1.2), (0.28, 0.38), (1.2, 2.0)), levels=(1.0,)),
    Category("Chair", "chair", "floor", _s((0.42, 0.55), (0.45, 0.55), (0.8, 1.0))),
    Category("Stool", "chair", "floor", _s((0.35, 0.45), (0.35, 0.45), (0.6, 0.8))),
    Category("ArmChair", "sofa", "floor", _s((0.7, 1.0), (0.75, 0.95), (0.75, 1.0)), levels=(0.5,)),
    Category("Sofa", "sofa", "floor", _s((1.6, 2.4), (0.8, 1.0), (0.75, 0.95)), levels=(0.5,)),
    Category("Ottoman", "pouf", "floor", _s((0.45, 0.7), (0.45, 0.7), (0.38, 0.46))),
    Category("Bed", "bed", "floor", _s((1.0, 1.8), (1.9, 2.15), (0.8, 1.2)), levels=(0.5,)),
    Category("Fridge", "fridge", "floor", _s((0.6, 0.9), (0.6, 0.75), (1.5, 1.9))),
    Category("Stove", "stove", "floor", _s((0.6, 0.9), (0.6, 0.65), (0.88, 0.92)), levels=(1.0,)),
    Category("Toilet", "toilet", "floor", _s((0.36, 0.45), (0.6, 0.75), (0.7, 0.85)), levels=(1.0,)),
    Category("Bathtub", "bathtub", "floor", _s((0.7, 0.8), (1.5, 1.8), (0.5, 0.6)), levels=(1.0,)),
    Category("WashingMachine", "washer", "floor", _s((0.58, 0.62), (0.55, 0.62), (0.82, 0.88)), levels=(1.0,)),
    Category("GarbageCan", "bin", "floor", _s((0.25, 0.4), (0.25, 0.4), (0.35, 0.7))),
    Category("LaundryHamper", "bin", "floor", _s((0.35, 0.5), (0.3, 0.4), (0.5, 0.7))),
    Category("HousePlant", "plant", "floor", _s((0.3, 0.6), (0.3, 0.6), (0.5, 1.4))),
    Category("FloorLamp", "lamp", "floor", _s((0.3, 0.5), (0.3, 0.5), (1.4, 1.8))),
    Category("Rug", "slab", "floor", _s((1.0, 1.8), (0.7, 1.3), (0.01, 0.02))),
    Category("BathMat", "slab", "floor", _s((0.5, 0.8), (0.4, 0.55), (0.01, 0.02))),
    Category("BathScale", "slab", "floor", _s((0.28, 0.34), (0.28, 0.34), (0.03, 0.05))),
    Category("VacuumCleaner", "vacuum", "floor", _s((0.25, 0.35), (0.25, 0.35), (1.0, 1.2))),
    Category("Fireplace", "fireplace", "floor", _s((1.0, 1.6), (0.35, 0.5), (0.9, 1.2)), levels=(1.0,)),
    Category("Speaker", "box", "floor", _s((0.2, 0.3), (0.2, 0.3), (0.5, 1.0))),
    # kitchen appliances on counters
    Category("Sink", "sink", "part", _s((0.45, 0.7), (0.4, 0.45), (0.12, 0.2))),
    Category("Faucet", "faucet", "part", _s((0.06, 0.2), (0.15, 0.25), (0.2, 0.35))),
    Category("StoveBurner", "burner", "part", _s((0.16, 0.24), (0.16, 0.24), (0.02, 0.04))),
    Category("StoveKnob", "knob", "part", _s((0.04, 0.06), (0.03, 0.05), (0.04, 0.06))),
    Category("Microwave", "microwave", "surface", _s((0.45, 0.6), (0.32, 0.4), (0.26, 0.34)), on=_KITCHEN_SURF),
    Category("Toaster", "toaster", "surface", _s((0.25, 0.32), (0.16, 0.22), (0.18, 0.22)), on=_KITCHEN_SURF),
    Category("CoffeeMachine", "coffee_machine", "surface", _s((0.2, 0.3), (0.25, 0.35), (0.3, 0.42)),
             on=_KITCHEN_SURF),
    Category("Kettle", "kettle", "surface", _s((0.2, 0.26), (0.15, 0.2), (0.2, 0.28)), on=_KITCHEN_SURF),
    Category("Blender", "blender", "surface", _s((0.15, 0.2), (0.15, 0.2), (0.35, 0.45)), on=_KITCHEN_SURF),
    # food and kitchenware (Knife and ButterKnife share family and size on purpose)
    Category("Bread", "bread", "surface", _s((0.2, 0.32), (0.1, 0.14), (0.08, 0.12)), on=_KITCHEN_SURF),
    Category("Potato", "fruit", "surface", _FRUIT, on=_KITCHEN_SURF),
    Category("Egg", "fruit", "surface", _s((0.04, 0.05), (0.04, 0.05), (0.05, 0.06)), on=_KITCHEN_SURF),
    Category("Tomato", "fruit", "surface", _FRUIT, on=_KITCHEN_SURF),
    Category("Apple", "fruit", "surface", _FRUIT, on=_KITCHEN_SURF),
    Category("Onion", "fruit", "surface", _FRUIT, on=_KITCHEN_SURF),
    Category("Lettuce", "lettuce", "surface", _s((0.14, 0.2), (0.14, 0.2), (0.12, 0.18)), on=_KITCHEN_SURF),
    Category("Banana", "banana", "surface", _s((0.16, 0.22), (0.04, 0.06), (0.04, 0.06)), on=_KITCHEN_SURF),
    Category("Knife", "knife", "surface", _KNIFE, on=_KITCHEN_SURF),
    Category("ButterKnife", "knife", "surface", _KNIFE, on=_KITCHEN_SURF),
    Category("Fork", "utensil", "surface", _s((0.17, 0.21), (0.02, 0.03), (0.01, 0.02)), on=_KITCHEN_SURF),
    Category("Spoon", "utensil", "surface", _s((0.15, 0.2), (0.03, 0.04), (0.01, 0.02)), on=_KITCHEN_SURF),
    Category("Spatula", "utensil", "surface", _s((0.28, 0.34), (0.06, 0.08), (0.01, 0.02)), on=_KITCHEN_SURF),
    Category("Ladle", "utensil", "surface", _s((0.28, 0.34), (0.08, 0.1), (0.05, 0.07)), on=_KITCHEN_SURF),
    Category("Mug", "mug", "surface", _MUG, on=_KITCHEN_SURF + _SMALL_SURF),
    Category("Cup", "mug", "surface", _MUG, on=_KITCHEN_SURF + _SMALL_SURF),
    Category("Bowl", "bowl", "surface", _s((0.14, 0.22), (0.14, 0.22), (0.06, 0.1)), on=_KITCHEN_SURF),
    Category("Plate", "plate", "surface", _s((0.2, 0.28), (0.2, 0.28), (0.02, 0.03)), on=_KITCHEN_SURF),
    Category("Pot", "pot", "surface", _s((0.25, 0.35), (0.2, 0.28), (0.14, 0.22)), on=_KITCHEN_SURF),
    Category("Pan", "pan", "surface", _s((0.4, 0.5), (0.24, 0.3), (0.05, 0.08)), on=_KITCHEN_SURF),
    Category("CuttingBoard", "slab", "surface", _s((0.3, 0.45), (0.2, 0.3), (0.015, 0.03)), on=_KITCHEN_SURF),
    Category("Bottle", "bottle", "surface", _BOTTLE, on=_KITCHEN_SURF + _SMALL_SURF),
    Category("WineBottle", "bottle", "surface", _s((0.07, 0.09), (0.07, 0.09), (0.28, 0.34)), on=_KITCHEN_SURF),
    Category("SoapBottle", "bottle", "surface", _s((0.06, 0.09), (0.05, 0.07), (0.15, 0.22)),
             on=("Vanity", "CounterTop", "Bathtub")),
    Category("SprayBottle", "spray_bottle", "surface", _s((0.08, 0.11), (0.05, 0.08), (0.22, 0.3)),
             on=("Vanity", "CounterTop", "WashingMachine")),
    Category("SaltShaker", "shaker", "surface", _s((0.04, 0.05), (0.04, 0.05), (0.08, 0.11)), on=_KITCHEN_SURF),
    Category("PepperShaker", "shaker", "surface", _s((0.04, 0.05), (0.04, 0.05), (0.08, 0.11)), on=_KITCHEN_SURF),
    Category("DishSponge", "soap_bar", "surface", _s((0.08, 0.11), (0.05, 0.07), (0.025, 0.04)), on=_KITCHEN_SURF),
    Category("PaperTowelRoll", "roll", "surface", _ROLL, on=_KITCHEN_SURF),
    # bathroom small objects (ToiletPaper and PaperTowelRoll share a family on purpose)
    Category("HandTowel", "towel", "surface", _TOWEL, on=_TOWEL_SURF),
    Category("Towel", "towel", "surface", _TOWEL, on=_TOWEL_SURF),
    Category("ToiletPaper", "roll", "surface", _ROLL, on=("Toilet", "Vanity", "WallShelf")),
    Category("ScrubBrush", "brush", "floor", _s((0.1, 0.14), (0.1, 0.14), (0.35, 0.45))),
    Category("Plunger", "plunger", "floor", _s((0.12, 0.16), (0.12, 0.16), (0.4, 0.5))),
    Category("SoapBar", "soap_bar", "surface", _s((0.08, 0.1), (0.05, 0.06), (0.025, 0.035)),
             on=("Vanity", "Bathtub")),
    Category("Cloth", "soap_bar", "surface", _s((0.12, 0.2), (0.1, 0.14), (0.01, 0.03)), on=("Vanity", "Bathtub")),
    Category("Toothbrush", "utensil", "surface", _s((0.17, 0.2), (0.015, 0.02), (0.015, 0.025)), on=("Vanity",)),
    Category("ToothbrushHolder", "mug", "surface", _s((0.07, 0.09), (0.07, 0.09), (0.1, 0.12)), on=("Vanity",)),
    Category("TissueBox", "box", "surface", _s((0.12, 0.24), (0.11, 0.13), (0.08, 0.12)),
             on=("Vanity", "Nightstand", "SideTable", "Dresser")),
    Category("Candle", "candle", "surface", _s((0.05, 0.09), (0.05, 0.09), (0.08, 0.2)),
             on=("Vanity", "Bathtub", "CoffeeTable", "SideTable", "Dresser", "Fireplace")),
    # bedroom and living-room small objects (Book/Notebook and Pen/Pencil share families)
    Category("DeskLamp", "lamp", "surface", _s((0.15, 0.3), (0.15, 0.3), (0.35, 0.6)),
             on=("Desk", "Nightstand", "SideTable", "Dresser")),
    Category("RemoteControl", "remote", "surface", _s((0.04, 0.06), (0.15, 0.22), (0.015, 0.025)), on=_SMALL_SURF),
    Category("CellPhone", "remote", "surface", _s((0.07, 0.08), (0.14, 0.16), (0.008, 0.012)), on=_SMALL_SURF),
    Category("Laptop", "laptop", "surface", _s((0.3, 0.38), (0.22, 0.26), (0.2, 0.25)), on=("Desk", "CoffeeTable")),
    Category("Mouse", "mouse", "surface", _s((0.06, 0.07), (0.1, 0.12), (0.03, 0.04)), on=("Desk", "CoffeeTable")),
    Category("Keyboard", "keyboard", "surface", _s((0.35, 0.45), (0.12, 0.16), (0.02, 0.03)), on=("Desk",)),
    Category("AlarmClock", "clock", "surface", _s((0.1, 0.16), (0.06, 0.09), (0.08, 0.12)),
             on=("Nightstand", "Dresser", "Desk")),
    Category("Book", "book", "surface", _BOOK, on=("Bookshelf", "Desk", "Nightstand", "CoffeeTable", "SideTable")),
    Category("Notebook", "book", "surface", _BOOK, on=("Desk", "Nightstand", "Bookshelf", "CoffeeTable")),
    Category("Newspaper", "newspaper", "surface", _s((0.28, 0.35), (0.38, 0.45), (0.005, 0.015)), on=_SMALL_SURF),
    Category("Pen", "pen", "surface", _PEN, on=_SMALL_SURF),
    Category("Pencil", "pen", "surface", _PEN, on=_SMALL_SURF),
    Category("CD", "disc", "surface", _s((0.12, 0.12), (0.12, 0.12), (0.002, 0.01)), on=_SMALL_SURF + ("Bookshelf",)),
    Category("KeyChain", "keys", "surface", _SMALL, on=_SMALL_SURF),
    Category("CreditCard", "remote", "surface", _s((0.085, 0.086), (0.054, 0.055), (0.001, 0.002)), on=_SMALL_SURF),
    Category("Watch", "watch", "surface", _s((0.04, 0.05), (0.04, 0.05), (0.01, 0.015)), on=_SMALL_SURF),
    Category("Box", "box", "surface", _s((0.2, 0.4), (0.2, 0.4), (0.15, 0.3)), on=_SMALL_SURF + ("Bookshelf",)),
    Category("Vase", "vase", "surface", _s((0.1, 0.2), (0.1, 0.2), (0.2, 0.4)), on=_SMALL_SURF + _KITCHEN_SURF),
    Category("Statue", "statue", "surface", _s((0.1, 0.2), (0.1, 0.2), (0.2, 0.4)), on=_SMALL_SURF + ("Bookshelf",)),
    Category("TeddyBear", "statue", "surface", _s((0.2, 0.3), (0.15, 0.25), (0.25, 0.35)), on=("Bed", "Dresser")),
    Category("BasketBall", "ball", "floor", _s((0.24, 0.24), (0.24, 0.24), (0.24, 0.24))),
    Category("Pillow", "pillow", "surface", _s((0.4, 0.6), (0.3, 0.4), (0.1, 0.16)), on=("Bed", "Sofa", "ArmChair")),
    Category("Safe", "safe", "floor", _s((0.35, 0.5), (0.35, 0.45), (0.35, 0.5))),
    Category("GameConsole", "box", "surface", _s((0.25, 0.35), (0.2, 0.3), (0.04, 0.08)), on=("TVStand",)),
    # out-of-distribution only (never in train or test)
    Category("Dumbbell", "dumbbell", "floor", _s((0.3, 0.4), (0.1, 0.15), (0.1, 0.15)), ood_only=True),
    Category("BaseballBat", "bat", "floor", _s((0.8, 0.9), (0.06, 0.08), (0.06, 0.08)), ood_only=True),
    Category("TennisRacket", "racket", "floor", _s((0.6, 0.7), (0.25, 0.3), (0.03, 0.04)), ood_only=True),
    Category("DogBed", "pouf", "floor", _s((0.6, 0.9), (0.5, 0.7), (0.15, 0.25)), ood_only=True),
    Category("Globe", "globe", "surface", _s((0.25, 0.35), (0.25, 0.35), (0.35, 0.5)), on=_SMALL_SURF,
             ood_only=True),
    Category("ArtStand", "statue", "floor", _s((0.3, 0.5), (0.3, 0.5), (1.0, 1.5)), ood_only=True),
)
# fmt: on


@cache
def by_name() -> dict[str, Category]:
    table = {c.name: c for c in CATEGORIES}
    assert len(table) == len(CATEGORIES), "duplicate category"
    return table


def variant_ids(category: str, ood: bool = False) -> list[str]:
    """Geometry variants a split may draw from: in-distribution ones, or all for the OOD split."""
    count = VARIANTS_PER_CATEGORY if ood else IN_DISTRIBUTION_VARIANTS
    return [f"{category}/{k:02d}" for k in range(count)]


def size_jitter_range(category: str, extents: np.ndarray, spread: float = 0.15) -> tuple[float, float]:
    """Isotropic size factors that keep an instance of a variant within its category's real span
    (and within +-`spread`); a variant at the edge of the span still varies a little."""
    size = by_name()[category].size
    lo = max([1.0 - spread] + [r[0] / float(e) for r, e in zip(size, extents, strict=True) if e > 0])
    hi = min([1.0 + spread] + [r[1] / float(e) for r, e in zip(size, extents, strict=True) if e > 0])
    return (lo, hi) if hi - lo > 0.04 else (0.98, 1.02)


def variant_seen_in_training(variant: str) -> bool:
    """Whether a variant occurs in train scenes (variants 0..7; 8..11 are test-only, 12..15 OOD)."""
    return int(variant.split("/")[1]) < TRAIN_VARIANTS


def all_variant_ids() -> list[str]:
    return [f"{c.name}/{k:02d}" for c in CATEGORIES for k in range(VARIANTS_PER_CATEGORY)]
