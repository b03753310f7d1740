"""Everything one ``ifr reproduce`` run is configured by, in one dataclass written next to its outputs."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, get_args

from services.common.schemas.scenes import RoomType
from services.reproduce.methods import METHODS

ROOM_TYPES: tuple[str, ...] = get_args(RoomType)
BUDGETS = ("0.1", "0.2", "stop")  # 10% and 20% of the objects, the uncertainty-stop mode
PRESETS = {
    # loops x interactions per loop of each explore-train run: the paper's 5 x 1000 (docs/reference.md, Replay and
    # loops) for both network presets, the schedule the `cpu` preset was sized to train in minutes; only
    # Interaction-Exploration's own epochs shrink with it
    "cpu": {"loops": 5, "interactions_per_loop": 1000, "ie_epochs": 6},
    "paper": {"loops": 5, "interactions_per_loop": 1000, "ie_epochs": 20},
}
EDGE_VARIANTS: dict[str, dict[str, Any]] = {
    "prior only": {"mode": "prior_only"},
    "distance only": {"mode": "distance_only"},
    "gamma 1.0": {"mode": "br_prior", "gamma": 1.0},
    "gamma 0.4": {"mode": "br_prior", "gamma": 0.4},
    "gamma 0.6": {"mode": "br_prior", "gamma": 0.6},
    "gamma 0.8": {"mode": "br_prior", "gamma": 0.8},
}


@dataclass
class ReproduceConfig:
    """room_types: where to train and test. seeds: seeds 0..K-1 for ``seeded_methods``; every other
    method is played with seed 0. versions: model versions given per training role ("final",
    "random_explore", "no_binary_prior"), which are then not trained; with ``train`` off every role
    without one uses the version the model service serves. retrain: train again a saved version the
    model store does not hold (else that is an error). max_scenes: test scenes per set (None: all).
    """

    out: Path = Path("results")
    room_types: tuple[str, ...] = ROOM_TYPES
    preset: str = "cpu"
    seeds: int = 1
    seeded_methods: tuple[str, ...] = ("Ours-Final", "Abla-RandomExplore")
    methods: tuple[str, ...] = tuple(m.name for m in METHODS)
    budgets: tuple[str, ...] = ("0.1", "0.2", "stop")
    max_scenes: int | None = None
    max_train_scenes: int | None = None
    loops: int | None = None
    interactions_per_loop: int | None = None
    ie_epochs: int | None = None
    train: bool = True
    retrain: bool = False
    versions: dict[str, str] = field(default_factory=dict)
    transfer: bool = True
    edge_ablation: bool = True
    budget_rule: bool = False  # also play Random under the paper's release's budget rule (schedule.py)
    calibration: bool = True
    calibration_scenes: int = 10  # the training split's held-out scenes per room type (a run's validation scenes)
    bootstrap_resamples: int = 2000

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}")
        unknown = [r for r in self.room_types if r not in ROOM_TYPES]
        if unknown:
            raise ValueError(f"unknown room types {unknown}; known: {ROOM_TYPES}")
        names = {m.name for m in METHODS}
        bad = [m for m in (*self.methods, *self.seeded_methods) if m not in names]
        if bad:
            raise ValueError(f"unknown methods {bad}; known: {sorted(names)}")
        if not self.budgets or any(b not in BUDGETS for b in self.budgets):
            raise ValueError(f"budgets must be among {BUDGETS}, got {list(self.budgets)}")
        if self.seeds < 1:
            raise ValueError("seeds must be >= 1")

    def preset_value(self, name: str) -> int:
        given = getattr(self, name)
        return int(given if given is not None else PRESETS[self.preset][name])

    def seeds_of(self, method: str) -> range:
        return range(self.seeds if method in self.seeded_methods else 1)

    def training_schedule(self) -> dict[str, int]:
        """The preset's schedule as this run uses it (--loops and the like override it)."""
        return {name: self.preset_value(name) for name in ("loops", "interactions_per_loop", "ie_epochs")}

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["out"] = str(self.out)
        for name in ("loops", "interactions_per_loop", "ie_epochs"):
            data[name] = self.preset_value(name)
        return data
