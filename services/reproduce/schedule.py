"""The evaluation schedule of ``ifr reproduce``: every cell of the main table (method x room type x seed
x budget), the transfer matrix, the edge-initialisation ablation and the temperature-calibrated rows,
each played on its test scenes through real env episodes and saved as soon as it is done.

A failed training or cell is reported and skipped; the rest of the schedule goes on (``failures``).
What would make the tables wrong stops it instead, before anything is played (``preflight``): finished
cells made with another benchmark, preset or method configuration than this run (``ProvenanceMismatch``)
and a saved model version the model store does not hold (``MissingModelVersion``, unless --retrain).
"""

from __future__ import annotations

import dataclasses
import sys
import time
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import httpx
import numpy as np
from tqdm import tqdm

from services.common.clients.env import EnvClient
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.reproduce import metrics
from services.reproduce.beliefs import Beliefs, ModelBeliefs, ObservedOnly
from services.reproduce.cells import Cell, CellRecord, CellStore
from services.reproduce.config import EDGE_VARIANTS, ROOM_TYPES, ReproduceConfig
from services.reproduce.episode import SceneResult, play_scene
from services.reproduce.interaction_exploration import IEBeliefs
from services.reproduce.methods import BY_NAME, OURS, Method
from services.reproduce.provenance import CellProvenance, ProvenanceMismatch, RunContext, differences
from services.reproduce.training import MissingModelVersion, Trainer
from services.reproduce.truth import SceneTruth, scene_truth

TRANSFER_BUDGET = EDGE_BUDGET = "0.2"
RELEASE_RANDOM = "Random (release's budget rule)"


@dataclass
class Schedule:
    config: ReproduceConfig
    env: EnvClient
    model: ModelClient
    trainer: Trainer
    context: RunContext
    progress: Callable[[str], None] = print
    failures: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.store = CellStore(self.config.out / "cells")
        self._truths: dict[str, SceneTruth] = {}
        self._scenes: dict[str, list[str]] = {}

    # --- scenes ---------------------------------------------------------------------------------
    def test_scenes(self, test_set: str) -> list[str]:
        """Test scene ids of a room type (split "test") or of the OOD set (every room type), by id."""
        if test_set not in self._scenes:
            if test_set == "ood":
                found = self.env.iter_scenes(split="ood")
            else:
                found = self.env.iter_scenes(split="test", room_type=test_set)
            ids = sorted(s.scene_id for s in found)
            self._scenes[test_set] = ids[: self.config.max_scenes] if self.config.max_scenes else ids
        return self._scenes[test_set]

    def validation_split(self, room: str) -> tuple[list[str], list[str]]:
        """(calibration scenes, test scenes) of a room: the temperature is fitted on the training split's
        held-out validation scenes (the last ``calibration_scenes`` by id, the ones an explore-train run
        holds out and never trains on), and the calibrated rows play every test scene, as the others do.
        No test scene reaches the fit."""
        ids = sorted(s.scene_id for s in self.env.iter_scenes(split="train", room_type=room))
        return ids[-self.config.calibration_scenes :], self.test_scenes(room)

    def truth(self, scene_id: str) -> SceneTruth:
        if scene_id not in self._truths:
            self._truths[scene_id] = scene_truth(self.env.ground_truth(scene_id))
        return self._truths[scene_id]

    # --- methods --------------------------------------------------------------------------------
    def beliefs(self, method: Method, room: str, seed: int) -> tuple[Beliefs, str | None]:
        """The beliefs a cell plays, and the version of the networks behind them (None: none)."""
        if method.belief == "observed_only":
            return ObservedOnly(), None
        if method.belief == "interaction_exploration":
            net = self.trainer.interaction_exploration(room, seed)
            return IEBeliefs(net, self.env), self.trainer.ie_version(room, seed)
        assert method.training is not None
        version = self.trainer.version(method.training, room, seed)
        return ModelBeliefs(self.model, version, method.belief, method.edge_init), version

    def play_cell(
        self, cell: Cell, method: Method, scenes: list[str], *, keep_edges: bool = False
    ) -> CellRecord | None:
        """Play (or resume) one cell; None if it could not be played (the reason is in failures).
        A finished cell is reused only if it matches this run (else ProvenanceMismatch)."""
        done = self.store.finished(cell)
        if done is not None:
            found = self.mismatches(done, method, scenes)
            if found:
                raise ProvenanceMismatch(self.config.out, {what: [cell.label()] for what in found})
            return done
        try:
            beliefs, version = self.beliefs(method, cell.train_room, cell.seed)
            provenance = self.context.cell(method, [version] if version else [], cell.seed)
            resumed_from = self.resume_partial(cell, provenance)
            self.store.begin(cell, provenance)
            results = self.store.partial(cell)
            # into a log file (no terminal), one bar line per 30 s rather than one per scene
            interval = 0.1 if sys.stderr.isatty() else 30.0
            for scene_id in tqdm(scenes, desc=cell.label(), unit="scene", leave=False, mininterval=interval):
                if scene_id in results:
                    continue
                result = self.play_with_retries(method, beliefs, self.truth(scene_id), cell, keep_edges=keep_edges)
                self.store.append(cell, result)
                results[scene_id] = result
        except (ProvenanceMismatch, MissingModelVersion):
            raise  # the run's configuration is wrong, not this cell
        except Exception as exc:  # noqa: BLE001 - one cell's failure must not end the schedule
            self.failures.append(f"{cell.label()}: {type(exc).__name__}: {exc}")
            self.progress(f"FAILED {self.failures[-1]}")
            return None
        trained = getattr(beliefs, "trained", None)
        record = self.store.finish(
            cell,
            [results[s] for s in scenes],
            model_version=version,
            trained=trained,
            temperature=method.temperature,
            edge_init=method.edge_init,
            provenance=provenance.model_copy(update={"resumed_from": resumed_from}),
        )
        f1 = np.mean([r.final.f1 for r in record.scenes]) if record.scenes else float("nan")
        self.progress(f"done {cell.label()}: F1 {f1:.3f} over {len(record.scenes)} scenes (model {version or 'none'})")
        return record

    def mismatches(self, record: CellRecord, method: Method, scenes: list[str]) -> list[str]:
        """How a finished cell differs from what this run would play (``field: saved vs this run``);
        a cell saved without provenance is checked on its scenes only."""
        out = []
        if record.provenance is not None:
            out += differences(record.provenance, self.context.cell(method, [], record.seed))
        played = [s.scene_id for s in record.scenes]
        if played != scenes:
            out.append(f"test scenes: {_scene_span(played)} vs {_scene_span(scenes)}")
        return out

    def resume_partial(self, cell: Cell, provenance: CellProvenance) -> dict[str, object] | None:
        """Check the scenes a partial cell saved against this run: made with other settings, they
        stop the run (ProvenanceMismatch); played on another model version, they are dropped and the
        cell starts again (a cell plays one set of networks). Returns who played them, when that was
        another run."""
        saved = self.store.partial_provenance(cell)
        if saved is None:
            return None
        found = differences(saved, provenance)
        if found:
            raise ProvenanceMismatch(self.config.out, {what: [f"{cell.label()} (partial)"] for what in found})
        if saved.model_versions != provenance.model_versions:
            self.progress(
                f"{cell.label()}: its saved scenes were played on {saved.model_versions}, this run plays "
                f"{provenance.model_versions}: playing the cell again from its first scene"
            )
            self.store.discard_partial(cell)
            return None
        if saved.run_id == provenance.run_id:
            return None
        return {k: getattr(saved, k) for k in ("run_id", "command", "commit", "dirty")}

    def preflight(self) -> None:
        """Before anything is trained or played: every finished cell under the output directory must
        agree with this run on the benchmark and the preset (the tables combine them all), every
        finished cell this run would reuse on its method's configuration and scenes too
        (ProvenanceMismatch naming what differs); and every trained version a cell still to play
        needs must be in the model store (MissingModelVersion, unless --retrain)."""
        found: dict[str, list[str]] = {}
        planned = {cell: (method, scenes) for cell, method, scenes, _ in self.cells()}
        planned.update(self.calibration_plan())
        unknown = 0
        for record in self.store.records():
            if record.cell in planned:
                method, scenes = planned[record.cell]
                what = self.mismatches(record, method, scenes)
            elif record.provenance is not None:
                fields = ("benchmark_version", "benchmark_seed", "preset", "training_schedule")
                what = differences(record.provenance, self.context.cell(OURS, [], 0), fields)
            else:
                what = []
            unknown += record.provenance is None
            for item in what:
                found.setdefault(item, []).append(record.cell.label())
        if found:
            raise ProvenanceMismatch(self.config.out, found)
        if unknown:
            self.progress(
                f"{unknown} finished cells carry no provenance (saved before cells recorded it): reused, "
                "and reported with an unknown code version, benchmark version and preset"
            )
        missing = sorted(
            {
                gap
                for cell, (method, _) in planned.items()
                if self.store.finished(cell) is None
                for role in _roles(method)
                if (gap := self.trainer.missing_version(role, cell.train_room, cell.seed)) is not None
            }
        )
        if missing and not self.config.retrain:
            raise MissingModelVersion(self.trainer.missing_message(missing))

    def calibration_plan(self) -> dict[Cell, tuple[Method, list[str]]]:
        """The calibrated cells this run would play, with the temperature its state saved, without
        asking the model service anything (none for a room whose temperature is not fitted yet)."""
        out: dict[Cell, tuple[Method, list[str]]] = {}
        if not (self.config.calibration and OURS.name in self.config.methods):
            return out
        for room in self.config.room_types:
            validation, held_out = self.validation_split(room)
            if not validation or not held_out:
                continue
            saved = self.trainer.state.get(self.temperature_key(room)).get("temperature")
            if saved is None:
                continue  # fitted when first played; its cells are checked then
            method = dataclasses.replace(OURS, name="Ours-Final+T", temperature=float(saved))
            for budget in self.config.budgets:
                out[Cell("calibrated", method.name, room, room, 0, budget)] = (method, held_out)
        return out

    def play_with_retries(
        self, method: Method, beliefs: Beliefs, truth: SceneTruth, cell: Cell, *, keep_edges: bool, attempts: int = 3
    ) -> SceneResult:
        """A scene, replayed from the start in a new episode after a transient failure (connection
        errors, 5xx answers such as a restarting service); other errors go straight up."""
        for attempt in range(1, attempts + 1):
            rng = np.random.default_rng([cell.seed, zlib.crc32(truth.scene_id.encode())])
            try:
                return play_scene(method, beliefs, self.env, truth, cell.budget, rng, keep_edges=keep_edges)  # type: ignore[arg-type]
            except (httpx.TransportError, ApiError) as exc:
                transient = isinstance(exc, httpx.TransportError) or exc.status >= 500
                if not transient or attempt == attempts:
                    raise
                self.progress(f"retrying {truth.scene_id} after {type(exc).__name__}: {exc}")
                time.sleep(2.0 * attempt)
        raise AssertionError("unreachable")

    # --- the schedule ---------------------------------------------------------------------------
    def main_cells(self) -> Iterator[tuple[Cell, Method, list[str], bool]]:
        for room in self.config.room_types:
            for name in self.config.methods:
                method = BY_NAME[name]
                for seed in self.config.seeds_of(name):
                    for budget in self.config.budgets:
                        if budget == "stop" and not method.stops:
                            continue
                        keep = name == OURS.name and budget == "0.2" and seed == 0
                        yield Cell("main", name, room, room, seed, budget), method, self.test_scenes(room), keep

    def transfer_cells(self) -> Iterator[tuple[Cell, Method, list[str], bool]]:
        for room in self.config.room_types:
            for test_set in (*[r for r in ROOM_TYPES if r != room], "ood"):
                cell = Cell("transfer", OURS.name, room, test_set, 0, TRANSFER_BUDGET)
                yield cell, OURS, self.test_scenes(test_set), False

    def edge_cells(self) -> Iterator[tuple[Cell, Method, list[str], bool]]:
        for room in self.config.room_types:
            for label, edge_init in EDGE_VARIANTS.items():
                method = dataclasses.replace(OURS, name=f"Edges: {label}", edge_init=edge_init)
                yield Cell("edges", method.name, room, room, 0, EDGE_BUDGET), method, self.test_scenes(room), False

    def budget_rule_cells(self) -> Iterator[tuple[Cell, Method, list[str], bool]]:
        """Random under the paper's release's budget rule, beside the main table's Random (this
        system's rule): which rule the paper's Random figures fit."""
        method = dataclasses.replace(BY_NAME["Random"], name=RELEASE_RANDOM, budget_rule="release")
        for room in self.config.room_types:
            for budget in [b for b in self.config.budgets if b != "stop"]:
                yield Cell("budget_rule", method.name, room, room, 0, budget), method, self.test_scenes(room), False

    def calibrated_cells(self) -> Iterator[tuple[Cell, Method, list[str], bool]]:
        for room in self.config.room_types:
            validation, held_out = self.validation_split(room)
            if not validation or not held_out:
                continue
            temperature = self.temperature(room, validation)
            method = dataclasses.replace(OURS, name="Ours-Final+T", temperature=temperature)
            for budget in self.config.budgets:
                yield Cell("calibrated", method.name, room, room, 0, budget), method, held_out, False

    def temperature_key(self, room: str) -> str:
        # "trainval": fitted on the training split's validation scenes (a key without it held a fit on a
        # slice of the test split, made before; never reused)
        return f"temperature-trainval/{room}/seed0/{self.config.preset}"

    def temperature(self, room: str, validation: list[str]) -> float:
        """Fit on the scene priors of the calibration scenes (Ours-Final's version), kept in the state."""
        key = self.temperature_key(room)
        saved = self.trainer.state.get(key)
        if "temperature" in saved:
            return float(saved["temperature"])
        beliefs = ModelBeliefs(self.model, self.trainer.version("final", room, 0), "posterior")
        priors = [beliefs.prior(s, self.truth(s).num_objects) for s in validation]
        value = metrics.fit_temperature(priors, [self.truth(s).adjacency for s in validation])
        self.trainer.state.put(key, temperature=value, validation=validation)
        self.progress(f"temperature of {room} on {len(validation)} training-split validation scenes: T = {value:.3f}")
        return value

    def cells(self) -> list[tuple[Cell, Method, list[str], bool]]:
        out = list(self.main_cells())
        if self.config.transfer and OURS.name in self.config.methods:
            out += list(self.transfer_cells())
        if self.config.edge_ablation and OURS.name in self.config.methods:
            out += list(self.edge_cells())
        if self.config.budget_rule and "Random" in self.config.methods:
            out += list(self.budget_rule_cells())
        return out

    def run(self) -> list[CellRecord]:
        planned = self.cells()
        self.progress(f"{len(planned)} cells planned; finished ones are skipped")
        records = []
        for k, (cell, method, scenes, keep) in enumerate(planned, start=1):
            self.progress(f"[{k}/{len(planned)}] {cell.label()}: {len(scenes)} scenes")
            record = self.play_cell(cell, method, scenes, keep_edges=keep)
            if record is not None:
                records.append(record)
        if self.config.calibration and OURS.name in self.config.methods:
            try:
                calibrated = list(self.calibrated_cells())
            except MissingModelVersion:
                raise
            except Exception as exc:  # noqa: BLE001
                self.failures.append(f"calibration: {type(exc).__name__}: {exc}")
                calibrated = []
            for cell, method, scenes, keep in calibrated:
                record = self.play_cell(cell, method, scenes, keep_edges=keep)
                if record is not None:
                    records.append(record)
        return records


def _roles(method: Method) -> tuple[str, ...]:
    """The trained model versions a method's cells need (Interaction-Exploration's network is
    trained here, from a replay stream, not kept in the model store)."""
    if method.training is None or method.training == "interaction_exploration":
        return ()
    return (method.training,)


def _scene_span(ids: list[str]) -> str:
    if not ids:
        return "no scenes"
    return f"{len(ids)} scenes ({ids[0]} .. {ids[-1]})" if len(ids) > 1 else f"1 scene ({ids[0]})"


def scene_results(records: list[CellRecord]) -> list[SceneResult]:
    return [s for r in records for s in r.scenes]
