"""Parametric mesh families: one builder per family, looked up by the name categories.py gives."""

from __future__ import annotations

from collections.abc import Callable

import trimesh

from services.env.benchmark.families import appliances as ap
from services.env.benchmark.families import furniture as fu
from services.env.benchmark.families import objects as ob
from services.env.benchmark.families.furniture import Parts, Rng

Builder = Callable[[Rng, float, float, float], Parts]

FAMILIES: dict[str, Builder] = {
    # furniture and shell
    "cabinet": fu.cabinet,
    "table": fu.table,
    "shelf": fu.shelf,
    "chair": fu.chair,
    "sofa": fu.sofa,
    "pouf": fu.pouf,
    "bed": fu.bed,
    "bin": fu.bin_,
    "fireplace": fu.fireplace,
    "bathtub": fu.bathtub,
    "toilet": fu.toilet,
    "slab": fu.slab,
    "floor": fu.floor,
    "door": fu.door,
    "window": fu.window,
    "frame": fu.frame,
    "curtain": fu.curtain,
    "blinds": fu.blinds,
    # appliances, lights, controls, fixtures
    "fridge": ap.fridge,
    "stove": ap.stove,
    "burner": ap.burner,
    "knob": ap.knob,
    "sink": ap.sink,
    "faucet": ap.faucet,
    "microwave": ap.microwave,
    "toaster": ap.toaster,
    "coffee_machine": ap.coffee_machine,
    "kettle": ap.kettle,
    "blender": ap.blender,
    "washer": ap.washer,
    "range_hood": ap.range_hood,
    "air_conditioner": ap.air_conditioner,
    "tv": ap.tv,
    "laptop": ap.laptop,
    "vacuum": ap.vacuum,
    "safe": ap.safe,
    "lamp": ap.lamp,
    "sconce": ap.sconce,
    "ceiling_lamp": ap.ceiling_lamp,
    "ceiling_fan": ap.ceiling_fan,
    "grille": ap.grille,
    "disc": ap.disc,
    "wall_plate": ap.wall_plate,
    "thermostat": ap.thermostat,
    "shower_head": ap.shower_head,
    "lever": ap.lever,
    "holder": ap.holder,
    # small objects
    "bread": ob.bread,
    "fruit": ob.fruit,
    "lettuce": ob.lettuce,
    "banana": ob.banana,
    "knife": ob.knife,
    "utensil": ob.utensil,
    "mug": ob.mug,
    "bowl": ob.bowl,
    "plate": ob.plate,
    "pot": ob.pot,
    "pan": ob.pan,
    "bottle": ob.bottle,
    "spray_bottle": ob.spray_bottle,
    "shaker": ob.shaker,
    "soap_bar": ob.soap_bar,
    "roll": ob.roll,
    "towel": ob.towel,
    "brush": ob.brush,
    "plunger": ob.plunger,
    "candle": ob.candle,
    "remote": ob.remote,
    "mouse": ob.mouse,
    "keyboard": ob.keyboard,
    "clock": ob.clock,
    "book": ob.book,
    "newspaper": ob.newspaper,
    "pen": ob.pen,
    "keys": ob.keys,
    "watch": ob.watch,
    "box": ob.box_family,
    "vase": ob.vase,
    "statue": ob.statue,
    "ball": ob.ball,
    "pillow": ob.pillow,
    "plant": ob.plant,
    "dumbbell": ob.dumbbell,
    "bat": ob.bat,
    "racket": ob.racket,
    "globe": ob.globe,
}


def build_mesh(family: str, rng: Rng, size: tuple[float, float, float]) -> tuple[trimesh.Trimesh, list[float] | None]:
    """One mesh (metres, base at z = 0) from a family and a drawn size, plus the support levels
    (heights of faces that carry other objects) when the family records them itself."""
    parts = FAMILIES[family](rng, *size)
    levels = next((p.metadata["levels"] for p in parts if "levels" in p.metadata), None)
    mesh = trimesh.util.concatenate(parts)
    assert isinstance(mesh, trimesh.Trimesh)
    return mesh, levels
