"""Fitting a model version's calibration, and checking what is served, as a client of the services.

``fit``: the version plays the training split's held-out validation scenes (per room type the last
``scenes`` by id, the scenes an explore-train run validates on) with the paper's rule through env
episodes; its raw prior R^s (every entry) and raw posteriors (entries of rows not yet observed, after
each interaction) are collected against the ground truth, each map is chosen by held-out log loss
(``services.common.calibration.choose``) and set on the version. A scene of any other split is refused:
the test split must never reach a fit.

``check``: test scenes of each room type through robot sessions (served models, routed by room type)
at a budget: mean F1, and ECE of the prior and of the posterior over beliefs >= 0.1 and over all entries.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from services.common.adaptation import decide
from services.common.calibration import ECE_FLOOR, Choice, choose, ece
from services.common.clients.env import EnvClient
from services.common.clients.episode import SyncEpisodeSession, play_sync
from services.common.clients.model import ModelClient
from services.common.scoring import score_graph


class NotTrainingSplit(ValueError):
    """A scene outside the training split was about to reach a calibration fit."""


def validation_scenes(env: EnvClient, room_type: str, count: int) -> list[str]:
    """The training split's held-out scenes of ``room_type``: the last ``count`` by id (as a run holds out)."""
    ids = sorted(s.scene_id for s in env.iter_scenes(split="train", room_type=room_type))
    return ids[-count:]


@dataclass
class Entries:
    """Beliefs and their truth, with each entry's scene (to split scenes into fit and held-out halves)."""

    p: list[np.ndarray] = field(default_factory=list)
    y: list[np.ndarray] = field(default_factory=list)
    scene: list[np.ndarray] = field(default_factory=list)

    def add(self, belief: np.ndarray, truth: np.ndarray, scene: int) -> None:
        self.p.append(np.asarray(belief, dtype=np.float64).ravel())
        self.y.append(np.asarray(truth, dtype=np.float64).ravel())
        self.scene.append(np.full(self.p[-1].size, scene))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.concatenate(self.p), np.concatenate(self.y), np.concatenate(self.scene)


def _unobserved(belief: np.ndarray, truth: np.ndarray, observed: Iterable[int]) -> tuple[np.ndarray, np.ndarray]:
    rows = np.ones(belief.shape[0], dtype=bool)
    rows[list(observed)] = False
    return belief[rows], truth[rows]


def collect(
    env: EnvClient, model: ModelClient, version: str, scene_ids: list[str], budget_fraction: float
) -> tuple[Entries, Entries]:
    """(prior entries, posterior entries) of ``version``'s raw beliefs on ``scene_ids`` (training split only)."""
    prior, posterior = Entries(), Entries()
    for k, scene_id in enumerate(scene_ids):
        view = env.get_scene(scene_id)
        if view.split != "train":
            raise NotTrainingSplit(
                f"scene {scene_id} is in the {view.split} split: calibration fits on training scenes"
            )
        _collect_scene(env, model, version, scene_id, budget_fraction, k, prior, posterior)
    return prior, posterior


def _collect_scene(
    env: EnvClient,
    model: ModelClient,
    version: str,
    scene_id: str,
    budget_fraction: float,
    k: int,
    prior: Entries,
    posterior: Entries,
) -> None:
    truth = np.asarray(env.ground_truth(scene_id).adjacency, dtype=bool)
    beliefs = [np.asarray(model.prior(scene_id=scene_id, model_version=version, raw=True).scene_prior)]
    prior.add(beliefs[0], truth, k)

    def pick(session: SyncEpisodeSession) -> int | None:
        rule = decide(beliefs[-1], session.observed.keys(), budget_left=session.budget_left, stop_threshold=0.0)
        return rule.next_object

    with SyncEpisodeSession.open(env, scene_id, budget_fraction=budget_fraction) as session:

        def observe(_: int, __: list[int]) -> None:
            answer = model.posterior(scene_id=scene_id, observed=session.observed, model_version=version, raw=True)
            beliefs.append(np.asarray(answer.posterior))
            posterior.add(*_unobserved(beliefs[-1], truth, session.observed), k)

        play_sync(session, pick, observe)


@dataclass(frozen=True)
class Fitted:
    prior: Choice
    posterior: Choice
    scene_ids: list[str]


def fit(env: EnvClient, model: ModelClient, version: str, scene_ids: list[str], budget_fraction: float) -> Fitted:
    prior, posterior = collect(env, model, version, scene_ids, budget_fraction)
    return Fitted(choose(*prior.arrays()), choose(*posterior.arrays()), scene_ids)


@dataclass(frozen=True)
class RoomCheck:
    room_type: str
    scenes: int
    f1: float
    f1_per_scene: list[float]
    ece_prior: float
    ece_prior_all: float
    ece_posterior: float
    ece_posterior_all: float
    versions: list[str]
    routes: list[str]


def _check_scene(
    env: EnvClient,
    model: ModelClient,
    scene_id: str,
    budget_fraction: float,
    k: int,
    prior: Entries,
    posterior: Entries,
    *,
    version: str | None = None,
    rule: str = "auto",
) -> tuple[float, str, str]:
    """(F1, version, route) of one scene through a robot session (served models, or ``version``)."""
    truth = np.asarray(env.ground_truth(scene_id).adjacency, dtype=bool)
    robot = [model.create_session(scene_id=scene_id, budget_fraction=budget_fraction, model_version=version, rule=rule)]
    prior.add(np.asarray(robot[0].belief), truth, k)

    def pick(_: SyncEpisodeSession) -> int | None:
        return None if robot[-1].stop else robot[-1].next_object

    with SyncEpisodeSession.open(env, scene_id, budget_fraction=budget_fraction) as episode:

        def on_step(i: int, changed: list[int]) -> None:
            robot.append(model.observe(robot[-1].session_id, i, changed))
            posterior.add(*_unobserved(np.asarray(robot[-1].belief), truth, episode.observed), k)

        play_sync(episode, pick, on_step)
    return score_graph(np.asarray(robot[-1].graph), truth).f1, robot[0].model_version, robot[0].route


def validation_f1(
    env: EnvClient, model: ModelClient, version: str, scene_ids: list[str], budget_fraction: float, rule: str
) -> float:
    """Mean F1 of ``version`` (as served: calibrated) on ``scene_ids`` through robot sessions with ``rule``."""
    scores = [
        _check_scene(env, model, s, budget_fraction, k, Entries(), Entries(), version=version, rule=rule)[0]
        for k, s in enumerate(scene_ids)
    ]
    return float(np.mean(scores))


def check(
    env: EnvClient,
    model: ModelClient,
    room_type: str,
    scenes: int,
    budget_fraction: float,
    progress: Callable[[str], None] = lambda _: None,
) -> RoomCheck:
    """The first ``scenes`` test scenes of ``room_type`` through robot sessions of the served models."""
    ids = [s.scene_id for s in env.list_scenes(split="test", room_type=room_type, limit=scenes).items]
    prior, posterior = Entries(), Entries()
    f1s, versions, routes = [], set(), set()
    for k, scene_id in enumerate(ids):
        f1, version, route = _check_scene(env, model, scene_id, budget_fraction, k, prior, posterior)
        f1s.append(f1)
        versions.add(version)
        routes.add(route)
        progress(f"{room_type} {scene_id}: F1 {f1:.3f} ({version}, {route})")
    (pp, py, _), (qp, qy, _) = prior.arrays(), posterior.arrays()
    return RoomCheck(
        room_type=room_type,
        scenes=len(ids),
        f1=float(np.mean(f1s)),
        f1_per_scene=[round(f, 4) for f in f1s],
        ece_prior=ece(pp, py, floor=ECE_FLOOR),
        ece_prior_all=ece(pp, py),
        ece_posterior=ece(qp, qy, floor=ECE_FLOOR),
        ece_posterior_all=ece(qp, qy),
        versions=sorted(versions),
        routes=sorted(routes),
    )
