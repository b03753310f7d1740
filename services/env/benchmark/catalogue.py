"""The shipped catalogue: object counts of every seed-0 scene, so listing never builds geometry.

`catalogue_seed0.json` is written by `write_shipped()` (bench/bench_generate.py runs it) and checked
against fresh layouts by the tests; scenes missing from it are counted by running their layout.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

_PATH = Path(__file__).with_name("catalogue_seed0.json")


@cache
def shipped_counts() -> dict[str, int]:
    if not _PATH.exists():
        return {}
    return dict(json.loads(_PATH.read_text()))


def write_shipped(counts: dict[str, int]) -> None:
    _PATH.write_text(json.dumps(dict(sorted(counts.items())), indent=0) + "\n")
    shipped_counts.cache_clear()


def compute_counts(seed: int = 0) -> dict[str, int]:
    """Object counts of every scene of the benchmark from its layout (about 30 ms a scene)."""
    from services.env.benchmark.compose import compose
    from services.env.benchmark.scene import scene_id_for
    from services.env.benchmark.store import benchmark_definition

    return {
        scene_id_for(rt, sp, i, seed): len(compose(rt, sp, i, seed)[0].items) for rt, sp, i in benchmark_definition()
    }


if __name__ == "__main__":  # python -m services.env.benchmark.catalogue: refresh after changing layouts
    write_shipped(compute_counts())
