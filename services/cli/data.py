"""`ifr data ...`: build, inspect and picture the procedural IFR benchmark.

A typer sub-app; services/cli/main.py mounts it as `data`. Commands only parse options and call
services.env.benchmark; they hold no benchmark logic of their own.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from services.env.benchmark.scene import ROOM_TYPES, SPLITS

if TYPE_CHECKING:  # the store pulls in trimesh; keep `ifr --help` fast
    from services.env.benchmark.stats import SceneFigures
    from services.env.benchmark.store import BenchmarkStore

app = typer.Typer(help="Build, inspect and picture the procedural IFR benchmark (scenes, relations, statistics).")

DataDir = Annotated[
    Path | None, typer.Option("--data-dir", help="Cache directory (default: $IFR_DATA_DIR or var/data).")
]
Seed = Annotated[int, typer.Option("--seed", help="Benchmark seed; 0 is the reference benchmark.")]


def _store(data_dir: Path | None, seed: int) -> BenchmarkStore:
    from services.env.benchmark.store import BenchmarkStore, default_data_dir

    return BenchmarkStore(data_dir or default_data_dir(), seed=seed)


def _check(value: str | None, allowed: tuple[str, ...], name: str) -> None:
    if value is not None and value not in allowed:
        raise typer.BadParameter(f"{name} must be one of {', '.join(allowed)}", param_hint=f"--{name}")


@app.command()
def generate(
    room_type: Annotated[str | None, typer.Option("--room-type", help=f"One of {', '.join(ROOM_TYPES)}.")] = None,
    split: Annotated[str | None, typer.Option("--split", help=f"One of {', '.join(SPLITS)}.")] = None,
    seed: Seed = 0,
    data_dir: DataDir = None,
    workers: Annotated[int, typer.Option("--workers", help="Worker processes.")] = 1,
) -> None:
    """Build (or reuse) the cache of scenes, with a progress bar."""
    _check(room_type, ROOM_TYPES, "room-type")
    _check(split, SPLITS, "split")
    store = _store(data_dir, seed)
    start = time.perf_counter()
    built = store.generate(room_type=room_type, split=split, progress=True, workers=workers)
    total = len(store.list_scenes(room_type, split))
    typer.echo(
        f"{built} scenes built, {total - built} reused, in {time.perf_counter() - start:.1f} s under {store.data_dir}"
    )


@app.command()
def stats(
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object instead of the table.")] = False,
    sample: Annotated[
        int | None, typer.Option("--sample", help="Only the first N scenes of each room type and split.")
    ] = None,
    layout_only: Annotated[
        bool, typer.Option("--layout-only", help="From layouts, without building geometry.")
    ] = False,
    seed: Seed = 0,
    data_dir: DataDir = None,
    workers: Annotated[int, typer.Option("--workers", help="Worker processes when building.")] = 2,
) -> None:
    """Per room type and split, the benchmark's figures next to the paper's table; per room type, what
    its test split takes (unseen geometry, relation kinds, the category and 20%-interaction oracles);
    the shortcuts measured in leaks.py. Builds missing scenes first unless --layout-only."""
    from services.env.benchmark.leaks import height_separability, scale_identifies_variant
    from services.env.benchmark.stats import format_held_out_table, format_table, held_out_figures, summarise
    from services.env.benchmark.store import BENCHMARK_VERSION

    store = _store(data_dir, seed)
    scenes = [s for s in store.list_scenes() if sample is None or store.parse(s.scene_id)[2] < sample]
    missing = [] if layout_only else store.missing(s.scene_id for s in scenes)
    if missing:
        typer.echo(
            f"building {len(missing)} missing scenes of benchmark {BENCHMARK_VERSION} under {store.data_dir} "
            f"(once; the whole benchmark takes a few minutes on 2 cores)",
            err=True,
        )
        store.generate(progress=True, workers=workers, only=set(missing))
    figures = [_figures(store, s.scene_id, layout_only) for s in scenes]
    result = summarise(figures)
    result["test_split"] = held_out_figures(figures)
    accuracy, chance = scale_identifies_variant(figures)
    result["leaks"] = {
        "switch_vs_outlet_height_balanced_accuracy": height_separability(figures),
        "variant_from_scale_accuracy": accuracy,
        "variant_from_scale_chance": chance,
    }
    if as_json:
        typer.echo(json.dumps(result, indent=2, sort_keys=True))
        return
    typer.echo(format_table(result))
    typer.echo("")
    typer.echo(format_held_out_table(result["test_split"]))  # type: ignore[arg-type]
    typer.echo("\nshortcuts (leaks.py):")
    for key, value in result["leaks"].items():  # type: ignore[attr-defined]
        typer.echo(f"  {key:<44} {value:.3f}")
    typer.echo("\nby split (objects / interactive / relations per scene):")
    for room_type in ROOM_TYPES:
        for split in SPLITS:
            part = [f for f, s in zip(figures, scenes, strict=True) if s.room_type == room_type and s.split == split]
            if part:
                one = summarise(part)
                g = one["ood" if split == "ood" else room_type]
                assert isinstance(g, dict)
                typer.echo(
                    f"  {room_type:<12} {split:<6} {g['scenes']:>4} scenes  {g['objects_per_scene']:6.1f} "
                    f"{g['interactive_per_scene']:6.1f} {g['relations_per_scene']:6.1f}"
                )


def _figures(store: BenchmarkStore, scene_id: str, layout_only: bool) -> SceneFigures:
    from services.env.benchmark.stats import layout_figures

    return layout_figures(*store.parse(scene_id), store.seed) if layout_only else store.figures(scene_id)


@app.command()
def render(
    scene_id: Annotated[str, typer.Argument(help="e.g. kitchen-train-0000")],
    out: Annotated[Path, typer.Option("-o", "--out", help="PNG to write.")] = Path("scene.png"),
    seed: Seed = 0,
    data_dir: DataDir = None,
) -> None:
    """A top-down view of a scene with object ids and relation arrows."""
    from services.env.benchmark.render import render_scene

    try:
        scene = _store(data_dir, seed).load(scene_id)
    except KeyError:
        raise typer.BadParameter(f"unknown scene id {scene_id!r}", param_hint="SCENE_ID") from None
    typer.echo(f"wrote {render_scene(scene, out)}")


@app.command()
def gallery(
    category: Annotated[str, typer.Argument(help="e.g. LightSwitch")],
    out: Annotated[Path, typer.Option("-o", "--out", help="PNG to write.")] = Path("gallery.png"),
    data_dir: DataDir = None,
) -> None:
    """A category's geometry variants as point clouds."""
    from services.env.benchmark.categories import VARIANTS_PER_CATEGORY, by_name
    from services.env.benchmark.render import render_gallery

    if category not in by_name():
        raise typer.BadParameter(f"unknown category {category!r}", param_hint="CATEGORY")
    store = _store(data_dir, 0)
    points = [store.variant_points(f"{category}/{k:02d}") for k in range(VARIANTS_PER_CATEGORY)]
    typer.echo(f"wrote {render_gallery(category, points, out)}")
