"""Generate the whole benchmark and print its figures: time, cache load latency, peak memory, stats,
the test-split table (oracles) and the shortcuts of leaks.py (identical clouds included).

    .venv/bin/python bench/bench_generate.py [--data-dir DIR] [--workers 2] [--keep]

Targets (the benchmark's): 1,260 scenes in <= 10 min on 2 cores, each scene loads from the cache in
< 20 ms, peak memory < 4 GiB, no two objects with the same cloud. Uses a fresh directory unless
--data-dir points at an existing cache. The per-object sampler is timed next to the baseline it
replaces (one FPS-refined cloud, the v1 per-variant cost), as a ratio.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from services.env.benchmark.catalogue import shipped_counts
from services.env.benchmark.leaks import height_separability, identical_clouds, scale_identifies_variant
from services.env.benchmark.pointcloud import instance_points, sample_variant
from services.env.benchmark.stats import format_held_out_table, format_table, held_out_figures, summarise
from services.env.benchmark.store import BenchmarkStore


def time_samplers(variants: list[str]) -> None:
    """Per-object cloud: stratified instance sample vs the FPS-refined sample (v1, per variant)."""
    for v in variants:  # warm the per-process mesh caches of both
        instance_points(v, 0.3, 0)
        sample_variant(v, refine=False)
    t0 = time.perf_counter()
    for k, v in enumerate(variants * 10):
        instance_points(v, 0.1 * k, k)
    ours = (time.perf_counter() - t0) / (10 * len(variants))
    t0 = time.perf_counter()
    for v in variants:
        sample_variant(v)
    fps = (time.perf_counter() - t0) / len(variants)
    print(
        f"cloud per object: instance sample {ours * 1000:.2f} ms, FPS baseline {fps * 1000:.1f} ms, "
        f"ratio {fps / ours:.0f}x"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", type=Path, default=None)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep", action="store_true", help="keep the temporary cache")
    args = parser.parse_args()
    data_dir = args.data_dir or Path(tempfile.mkdtemp(prefix="ifr-bench-"))
    store = BenchmarkStore(data_dir)
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    time_samplers(["Chair/03", "StoveKnob/05", "Mug/01", "Sofa/07", "LightSwitch/02"])

    start = time.perf_counter()
    built = store.generate(progress=True, workers=args.workers)
    total = time.perf_counter() - start
    scenes = store.list_scenes()
    print(
        f"generated {built} scenes ({len(scenes)} in the benchmark) in {total:.1f} s "
        f"with {args.workers} workers under {data_dir}"
    )

    loads = []
    fresh = BenchmarkStore(data_dir)  # a new store: nothing cached in memory
    for summary in scenes:
        t0 = time.perf_counter()
        scene = fresh.load(summary.scene_id)
        loads.append(time.perf_counter() - t0)
        assert scene.num_objects == summary.num_objects
    ms = np.array(loads) * 1000
    print(
        f"cache load per scene: p50 {np.percentile(ms, 50):.2f} ms, p95 {np.percentile(ms, 95):.2f} ms, "
        f"max {ms.max():.2f} ms"
    )
    mismatched = [s.scene_id for s in scenes if shipped_counts().get(s.scene_id) != s.num_objects]
    print(f"shipped catalogue agrees with the built scenes: {not mismatched} ({len(mismatched)} differ)")

    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"peak memory (maxrss): this process {own:.0f} MiB, largest worker {children:.0f} MiB")
    size = sum(p.stat().st_size for p in data_dir.rglob("*") if p.is_file()) / 2**20
    print(f"cache size on disk: {size:.0f} MiB\n")

    figures = [fresh.figures(s.scene_id) for s in scenes]
    print(format_table(summarise(figures)))
    print()
    print(format_held_out_table(held_out_figures(figures)))
    same, objects = identical_clouds(fresh.load(s.scene_id) for s in scenes)
    accuracy, chance = scale_identifies_variant(figures)
    print(f"\nobjects sharing a byte-identical cloud: {same} of {objects}")
    print(f"LightSwitch vs Outlet by height alone, best balanced accuracy: {height_separability(figures):.3f}")
    print(f"variant named from scale alone (seen test objects): {accuracy:.3f} (chance {chance:.3f})")
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.data_dir is None and not args.keep:
        shutil.rmtree(data_dir)


if __name__ == "__main__":
    main()
