"""The joint posterior (services/common/joint.py) against the network's on the training split's
validation scenes, through robot sessions of the served models on a running stack.

Per scene and strength: a robot session gives the (calibrated) prior and, after each touch, the
network's posterior; the joint posterior is computed from them here, the next object is picked and the
stop decided on it (``decide`` with the session's rule, stop threshold and budget) and the graph is
``belief > tau``. Strength 0 is the network's posterior as served. Prints mean F1 per room type and
strength, and the paired difference to strength 0 with a bootstrap interval over scenes.

    IFR_* of the stack in the environment; python bench/probe_joint.py [--scenes 10] [--budget-fraction 0.2]
"""

from __future__ import annotations

import argparse

import numpy as np

from services.cli.calibrate import validation_scenes
from services.cli.model import ROOM_TYPES, _client, _env
from services.common.adaptation import decide, final_graph
from services.common.clients.episode import SyncEpisodeSession, play_sync
from services.common.joint import CANDIDATE, RATIO, joint_posterior
from services.common.scoring import score_graph


def play(env, model, scene_id: str, budget_fraction: float, strength: float, **knobs: float) -> float:
    truth = np.asarray(env.ground_truth(scene_id).adjacency, dtype=bool)
    state = model.create_session(scene_id=scene_id, budget_fraction=budget_fraction)
    prior = np.asarray(state.belief)
    n = prior.shape[0]
    belief = [prior]
    observed: dict[int, np.ndarray] = {}

    def pick(episode: SyncEpisodeSession) -> int | None:
        d = decide(
            belief[-1],
            observed.keys(),
            budget_left=episode.budget_left,
            stop_threshold=state.stop_threshold,
            rule=state.rule,  # type: ignore[arg-type]
        )
        return d.next_object

    def on_step(i: int, changed: list[int]) -> None:
        nonlocal state
        state = model.observe(state.session_id, i, changed)
        row = np.zeros(n, dtype=np.float32)
        row[changed] = 1.0
        observed[i] = row
        belief.append(joint_posterior(prior, np.asarray(state.belief), observed, strength=strength, **knobs))

    with SyncEpisodeSession.open(env, scene_id, budget_fraction=budget_fraction) as episode:
        play_sync(episode, pick, on_step)
    model.delete_session(state.session_id)
    return score_graph(final_graph(belief[-1], state.tau), truth).f1


def interval(d: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
    means = [rng.choice(d, d.size).mean() for _ in range(2000)]
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--budget-fraction", type=float, default=0.2)
    parser.add_argument("--strengths", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    parser.add_argument("--room-type", nargs="+", default=list(ROOM_TYPES))
    parser.add_argument("--candidate", type=float, default=CANDIDATE, help="the joint posterior's candidate floor")
    parser.add_argument("--ratio", type=float, default=RATIO, help="the joint posterior's look-alike ratio")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    every: dict[float, list[float]] = {s: [] for s in args.strengths}
    knobs = {"candidate": args.candidate, "ratio": args.ratio}
    with _client() as model, _env() as env:
        for room in args.room_type:
            ids = validation_scenes(env, room, args.scenes)
            f1 = {
                s: np.array([play(env, model, i, args.budget_fraction, s, **knobs) for i in ids])
                for s in args.strengths
            }
            cells = []
            for s in args.strengths:
                every[s].extend(f1[s])
                cells.append(f"s={s:g} {f1[s].mean():.3f}" + ("" if s == 0 else paired(f1[s] - f1[0.0], rng)))
            print(f"{room:<12} {len(ids)} scenes  " + "  ".join(cells), flush=True)
    base = np.array(every[0.0])
    for s in args.strengths[1:]:
        print(
            f"all rooms s={s:g}: {np.mean(every[s]):.3f} vs {base.mean():.3f}" + paired(np.array(every[s]) - base, rng)
        )


def paired(d: np.ndarray, rng: np.random.Generator) -> str:
    lo, hi = interval(d, rng)
    return f" (paired {d.mean():+.3f} [{lo:+.3f}, {hi:+.3f}])"


if __name__ == "__main__":
    main()
