"""Room types: shell sizes, category pools with presence probabilities and counts, control odds.

Counts here were tuned so that generated statistics match the paper's table (see stats.py and
the slow test). Controls (switches, remotes, knobs, mice, thermostats, shower handles) are not in
the pools: layout.py adds them for the appliances they drive, by room logic.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from services.env.benchmark.scene import RoomType


@dataclass(frozen=True)
class Pool:
    category: str
    p: float  # probability that the category appears in a scene
    lo: int = 1
    hi: int = 1  # count uniform in [lo, hi] when it appears


@dataclass(frozen=True)
class RoomSpec:
    area: tuple[float, float]  # floor area, square metres
    height: tuple[float, float]
    windows: tuple[int, int]
    pool: tuple[Pool, ...]
    # probability that a light, fan or blind gets a wall switch (ceiling lamps always do)
    switch_p: dict[str, float] = field(default_factory=dict)
    mouse_p: float = 0.6
    panel_max: int = 3  # switches in the panel by the door
    outlet_high: float = 0.35  # share of outlets at switch height (above counters and desks, accessible rooms)


def _p(category: str, p: float, lo: int = 1, hi: int = 1) -> Pool:
    return Pool(category, p, lo, hi)


# fmt: off
ROOMS: dict[RoomType, RoomSpec] = {
    "kitchen": RoomSpec(
        area=(20.0, 34.0), height=(2.5, 2.8), windows=(1, 2),
        switch_p={"CeilingFan": 0.8, "WallLamp": 0.2}, panel_max=4, outlet_high=0.65,
        pool=(
            _p("Outlet", 0.9, 2, 6), _p("SmokeDetector", 0.5), _p("GarbageCan", 0.05), _p("HousePlant", 0.5, 1, 3),
            _p("Painting", 0.3), _p("Clock", 0.4), _p("Calendar", 0.3),
            _p("CounterTop", 1.0, 3, 5), _p("KitchenIsland", 0.3), _p("Cabinet", 0.6, 1, 3),
            _p("WallCabinet", 0.9, 2, 5), _p("Fridge", 0.95), _p("Stove", 1.0), _p("RangeHood", 0.5),
            _p("Sink", 0.7), _p("Dishwasher", 0.1), _p("DiningTable", 0.5), _p("Chair", 0.7, 2, 6),
            _p("Stool", 0.3, 2, 3), _p("WallShelf", 0.4), _p("CeilingLamp", 0.35, 1, 2), _p("CeilingFan", 0.08),
            _p("WallLamp", 0.3, 1, 2),
            _p("Microwave", 0.85), _p("Toaster", 0.2), _p("CoffeeMachine", 0.1), _p("Kettle", 0.03),
            _p("Blender", 0.3), _p("Bread", 0.6), _p("Potato", 0.6, 1, 2), _p("Egg", 0.5, 1, 3),
            _p("Tomato", 0.6, 1, 2), _p("Apple", 0.6, 1, 2), _p("Onion", 0.6, 1, 4), _p("Lettuce", 0.6),
            _p("Banana", 0.6), _p("Knife", 0.95, 2, 5), _p("ButterKnife", 0.5, 1, 3), _p("Fork", 0.9, 2, 6),
            _p("Spoon", 0.9, 2, 6), _p("Spatula", 0.7), _p("Ladle", 0.6), _p("Mug", 0.6, 1, 2),
            _p("Cup", 0.9, 2, 6), _p("Bowl", 0.8, 1, 4), _p("Plate", 0.8, 2, 6), _p("Pot", 0.5), _p("Pan", 0.55, 1, 2),
            _p("Bottle", 0.7, 2, 5), _p("WineBottle", 0.5, 1, 3), _p("SaltShaker", 0.8), _p("PepperShaker", 0.8),
            _p("CuttingBoard", 0.6), _p("DishSponge", 0.1), _p("PaperTowelRoll", 0.7), _p("SoapBottle", 0.7),
            _p("SprayBottle", 0.05), _p("Vase", 0.4), _p("AirConditioner", 0.05),
        ),
    ),
    "bathroom": RoomSpec(
        area=(5.0, 10.0), height=(2.4, 2.7), windows=(0, 1),
        switch_p={"ExhaustFan": 0.4, "WallLamp": 0.4}, panel_max=3, outlet_high=0.6,
        pool=(
            _p("Outlet", 0.8, 2, 4), _p("GarbageCan", 0.2), _p("HousePlant", 0.4), _p("Painting", 0.4),
            _p("CeilingLamp", 0.95), _p("WallLamp", 0.4, 1, 2),
            _p("ExhaustFan", 0.6), _p("Toilet", 1.0), _p("Vanity", 1.0), _p("Sink", 1.0, 1, 2), _p("Bathtub", 0.7),
            _p("ShowerHead", 0.1), _p("ShowerCurtain", 0.5), _p("Mirror", 0.9, 1, 2), _p("ToiletPaper", 0.9, 1, 3),
            _p("ToiletPaperHanger", 0.9), _p("HandTowel", 0.5, 1, 2), _p("HandTowelHolder", 0.5, 1, 2),
            _p("Towel", 0.9, 2, 4), _p("TowelHolder", 0.8, 1, 2), _p("ScrubBrush", 0.7), _p("Plunger", 0.6),
            _p("SprayBottle", 0.8, 1, 2), _p("SoapBar", 0.8, 1, 3), _p("SoapBottle", 0.9, 1, 3), _p("Cloth", 0.8),
            _p("WallShelf", 0.7, 1, 2), _p("Candle", 0.2), _p("Toothbrush", 0.8, 1, 4), _p("ToothbrushHolder", 0.6),
            _p("TissueBox", 0.6), _p("BathMat", 0.8, 1, 2), _p("BathScale", 0.4), _p("LaundryHamper", 0.6),
            _p("WashingMachine", 0.1), _p("Cabinet", 0.5), _p("Bottle", 0.6, 1, 5),
        ),
    ),
    "bedroom": RoomSpec(
        area=(11.0, 22.0), height=(2.5, 2.8), windows=(1, 2),
        switch_p={"CeilingFan": 0.9, "WallLamp": 0.5, "FloorLamp": 0.3, "Blinds": 0.15}, mouse_p=0.5, panel_max=4,
        pool=(
            _p("Outlet", 0.9, 1, 4), _p("SmokeDetector", 0.5), _p("GarbageCan", 0.2), _p("HousePlant", 0.5, 1, 2),
            _p("Painting", 0.6, 1, 3), _p("Clock", 0.4), _p("CeilingLamp", 0.9), _p("CeilingFan", 0.2),
            _p("WallLamp", 0.3, 2, 2), _p("Bed", 1.0), _p("Pillow", 0.95, 2, 6), _p("Nightstand", 0.9, 1, 2),
            _p("Dresser", 0.7), _p("Desk", 0.5), _p("Chair", 0.5), _p("ArmChair", 0.3), _p("Wardrobe", 0.6),
            _p("Bookshelf", 0.5), _p("Mirror", 0.5), _p("DeskLamp", 0.25), _p("FloorLamp", 0.2),
            _p("Television", 0.2, 1, 2), _p("TVStand", 0.2), _p("Laptop", 0.25), _p("Keyboard", 0.2),
            _p("CellPhone", 0.5), _p("AlarmClock", 0.3), _p("Book", 0.7, 2, 5), _p("Notebook", 0.5, 1, 2),
            _p("Newspaper", 0.15), _p("Pen", 0.5, 1, 2), _p("Pencil", 0.4, 1, 2), _p("CD", 0.5, 1, 5),
            _p("KeyChain", 0.6), _p("CreditCard", 0.5), _p("Watch", 0.5), _p("Box", 0.6, 1, 4), _p("Vase", 0.5),
            _p("Poster", 0.4, 1, 2), _p("Blinds", 0.6), _p("Curtains", 0.6), _p("Rug", 0.6),
            _p("LaundryHamper", 0.5), _p("Safe", 0.05), _p("Candle", 0.1), _p("TeddyBear", 0.4),
            _p("BasketBall", 0.2), _p("Statue", 0.5, 1, 2), _p("Mug", 0.3), _p("Bottle", 0.4), _p("TissueBox", 0.5),
            _p("AirConditioner", 0.1), _p("SideTable", 0.3),
        ),
    ),
    "living_room": RoomSpec(
        area=(18.0, 34.0), height=(2.5, 2.9), windows=(1, 3),
        switch_p={"CeilingFan": 0.9, "WallLamp": 0.3, "FloorLamp": 0.3, "Blinds": 0.15}, panel_max=4,
        pool=(
            _p("Outlet", 0.9, 2, 5), _p("SmokeDetector", 0.5), _p("GarbageCan", 0.03), _p("HousePlant", 0.8, 1, 3),
            _p("Painting", 0.7, 1, 3), _p("Clock", 0.5), _p("CeilingLamp", 0.65), _p("CeilingFan", 0.07),
            _p("WallLamp", 0.35, 1, 2),
            _p("Sofa", 1.0), _p("ArmChair", 0.7, 1, 2), _p("CoffeeTable", 0.9),
            _p("SideTable", 0.7, 1, 2), _p("TVStand", 0.7), _p("Television", 0.2, 1, 2), _p("FloorLamp", 0.12, 1, 2),
            _p("DeskLamp", 0.05), _p("Bookshelf", 0.6), _p("Book", 0.75, 3, 6), _p("Newspaper", 0.5, 1, 2),
            _p("Pen", 0.35, 1, 3), _p("Pencil", 0.15), _p("CellPhone", 0.2), _p("Laptop", 0.03),
            _p("Pillow", 0.95, 2, 7), _p("Rug", 0.7), _p("Curtains", 0.6), _p("Blinds", 0.6), _p("Box", 0.5, 1, 2),
            _p("Statue", 0.7, 1, 4), _p("Vase", 0.7, 1, 4), _p("KeyChain", 0.6),
            _p("CreditCard", 0.5), _p("Watch", 0.5), _p("Speaker", 0.6, 1, 3), _p("GameConsole", 0.4),
            _p("VacuumCleaner", 0.05), _p("Ottoman", 0.4), _p("Fireplace", 0.3), _p("Bowl", 0.4),
            _p("Chair", 0.4, 1, 3), _p("DiningTable", 0.25), _p("AirConditioner", 0.03),
            _p("Mug", 0.4), _p("TissueBox", 0.4), _p("CD", 0.3, 1, 3),
        ),
    ),
}
# fmt: on

# The out-of-distribution split: apartment-style rooms (RoboTHOR-like), a smaller shared pool with
# categories never seen in train, taller ceilings, and only the geometry variants held out.
OOD_ONLY_POOL: tuple[Pool, ...] = (
    _p("Dumbbell", 0.5, 1, 3),
    _p("BaseballBat", 0.3),
    _p("TennisRacket", 0.3),
    _p("DogBed", 0.3),
    _p("Globe", 0.4, 1, 2),
    _p("ArtStand", 0.4, 1, 2),
    # apartment clutter, whatever the room: many things of few kinds
    _p("Box", 0.9, 3, 8),
    _p("Vase", 0.8, 2, 5),
    _p("Painting", 0.8, 1, 3),
    _p("Chair", 0.5, 1, 2),
)
# fmt: off
OOD_CATEGORIES: frozenset[str] = frozenset({
    "Outlet", "GarbageCan", "Box", "Painting", "CeilingLamp", "FloorLamp", "Sofa", "ArmChair",
    "CoffeeTable", "Vase", "Television", "Bookshelf", "Book", "CellPhone", "Laptop", "Pillow", "Egg",
    "Tomato", "Newspaper", "Candle", "Bed", "Desk", "Chair", "Pen", "CounterTop", "Fridge", "Stove", "Sink",
    "Microwave", "Bread", "Apple", "Knife", "Toilet", "Vanity", "Mirror", "ToiletPaper",
    "ToiletPaperHanger", "DiningTable",
})
# fmt: on
OOD_SCALE = {"area": 1.3, "height": 1.1}
# OOD rooms are fuller (RoboTHOR apartments hold many things of few kinds): (extra presence
# probability, extra count) for small background things, floor background, many-to-many categories
OOD_BOOSTS: dict[str, tuple[float, int]] = {"small": (0.6, 6), "floor": (0.3, 1), "related": (0.04, 0)}
