"""Generate the whole benchmark and print its figures: time, cache load latency, peak memory, stats.

    .venv/bin/python bench/bench_generate.py [--data-dir DIR] [--workers 2] [--keep]

Targets (issue 3): 1,260 scenes in <= 10 min on 2 cores, each scene loads from the cache in < 20 ms,
peak memory < 4 GiB. Uses a fresh directory unless --data-dir points at an existing cache.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from services.env.benchmark.catalogue import shipped_counts
from services.env.benchmark.stats import format_table, summarise
from services.env.benchmark.store import BenchmarkStore


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", type=Path, default=None)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep", action="store_true", help="keep the temporary cache")
    args = parser.parse_args()
    data_dir = args.data_dir or Path(tempfile.mkdtemp(prefix="ifr-bench-"))
    store = BenchmarkStore(data_dir)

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

    print(format_table(summarise(fresh.figures(s.scene_id) for s in scenes)))
    if args.data_dir is None and not args.keep:
        shutil.rmtree(data_dir)


if __name__ == "__main__":
    main()
