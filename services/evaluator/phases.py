"""The phases of remote evaluation and the tasks of a submission (scene x budget, in a fixed order,
so a score is reproducible).

- dev: the first scenes of each room type's public test split (what a local run with the same evaluator
  code plays, see ``ifr evaluate``); a generous quota.
- test: hidden scenes, the benchmark's test split generated from ``IFR_EVAL_TEST_SEED`` (held-out
  geometry as in the public test split), under opaque ids; a small quota.
- final: more hidden scenes of the same seed, after the test phase's (indices ``test_scenes`` on), which
  no test submission ever played; by invitation only: the organisers re-run the test board's top K
  there (``final.py``), as BEHAVIOR's challenge does.
"""

from __future__ import annotations

from dataclasses import dataclass

from services.common.clients.env import AsyncEnvClient
from services.common.errors import ApiError
from services.common.hidden_scenes import hidden_scene_id, hidden_seed
from services.common.schemas.submissions import Phase, Task
from services.evaluator.config import EvaluatorSettings

ROOM_TYPES = ("kitchen", "bathroom", "bedroom", "living_room")


@dataclass(frozen=True)
class PhaseConfig:
    name: str
    room_types: tuple[str, ...]
    scenes_per_room_type: int
    budgets: tuple[float, ...]
    daily_quota: int
    seed: int | None  # test and final phases: the hidden seed (never leaves the server); dev: None
    first_index: int = 0  # final: its scenes start after the test phase's

    @property
    def hidden(self) -> bool:
        return self.name in ("test", "final")

    @property
    def by_invitation(self) -> bool:
        return self.name == "final"

    @property
    def available(self) -> bool:
        return not self.hidden or self.seed is not None

    def public(self) -> Phase:
        description = {
            "dev": "public test-split scenes: the same as a local run of `ifr evaluate`",
            "test": "hidden scenes (held-out geometry) generated from a seed only the server holds",
            "final": "more hidden scenes, which no test submission saw: the test board's top K, re-run",
        }[self.name]
        return Phase(
            name=self.name,  # type: ignore[arg-type]
            description=description,
            hidden=self.hidden,
            available=self.available,
            by_invitation=self.by_invitation,
            room_types=list(self.room_types),
            scenes_per_room_type=self.scenes_per_room_type,
            budgets=list(self.budgets),
            daily_quota=self.daily_quota,
        )


def _csv(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def phases_from(settings: EvaluatorSettings) -> dict[str, PhaseConfig]:
    room_types = tuple(_csv(settings.room_types))
    unknown = set(room_types) - set(ROOM_TYPES)
    if unknown or not room_types:
        raise ValueError(f"IFR_EVALUATOR_ROOM_TYPES: unknown room types {sorted(unknown)}; use {ROOM_TYPES}")
    budgets = tuple(float(b) for b in _csv(settings.budgets))
    if not budgets or not all(0 < b <= 1 for b in budgets):
        raise ValueError("IFR_EVALUATOR_BUDGETS: budget fractions in (0, 1], comma-separated")
    seed = hidden_seed(settings.eval_test_seed)
    if settings.test_scenes + settings.final_scenes > 90:
        raise ValueError("IFR_EVALUATOR_TEST_SCENES + IFR_EVALUATOR_FINAL_SCENES: at most 90 (the test split's size)")
    phases = {
        "dev": PhaseConfig("dev", room_types, settings.dev_scenes, budgets, settings.dev_quota, None),
        "test": PhaseConfig("test", room_types, settings.test_scenes, budgets, settings.test_quota, seed),
    }
    if settings.final_scenes:
        final_seed = seed
        phases["final"] = PhaseConfig(
            "final", room_types, settings.final_scenes, budgets, 0, final_seed, settings.test_scenes
        )
    return phases


async def phase_tasks(phase: PhaseConfig, env: AsyncEnvClient) -> list[Task]:
    """Room type by room type, scene by scene, budget by budget: the same list for every submission."""
    scenes: list[tuple[str, str]] = []
    for room_type in phase.room_types:
        if phase.hidden:
            if phase.seed is None:
                raise ApiError(409, "phase_unavailable", f"the {phase.name} phase is not configured on this server")
            indices = range(phase.first_index, phase.first_index + phase.scenes_per_room_type)
            ids = [hidden_scene_id(phase.seed, room_type, i) for i in indices]
        else:
            page = await env.list_scenes(split="test", room_type=room_type, limit=phase.scenes_per_room_type)
            ids = [s.scene_id for s in page.items]
        scenes += [(room_type, scene_id) for scene_id in ids]
    tasks: list[Task] = []
    for room_type, scene_id in scenes:
        for budget in phase.budgets:
            tasks.append(Task(task=len(tasks), scene_id=scene_id, room_type=room_type, budget_fraction=budget))
    return tasks
