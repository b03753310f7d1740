"""``python -m services.policies.random --port 9101``: acts on untouched objects uniformly at random
until the budget is spent, and predicts exactly the rows it observed (the Random baseline of the
paper's table). Its draws depend only on ``--seed`` and the scene, so a run is reproducible."""

from __future__ import annotations

import hashlib
import random as _random

from services.common.policy_server import arguments, protocol_app, run
from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyObservation, PolicyPrediction
from services.policies.memory import Episodes, observed_edges


class RandomPolicy:
    name = "random"
    description = "uniformly random untouched objects; predicts the observed rows only"

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.episodes = Episodes()
        self._rngs: dict[str, _random.Random] = {}

    def _rng(self, observation: PolicyObservation) -> _random.Random:
        if observation.scene is not None or observation.episode_id not in self._rngs:
            key = hashlib.sha256(f"{self.seed}:{observation.budget}".encode())
            if observation.scene is not None:
                key.update(observation.scene.centres.tobytes())
            self._rngs[observation.episode_id] = _random.Random(key.hexdigest())
            while len(self._rngs) > self.episodes.capacity:
                self._rngs.pop(next(iter(self._rngs)))
        return self._rngs[observation.episode_id]

    async def act(self, observation: PolicyObservation) -> PolicyAction:
        rng = self._rng(observation)
        memory = self.episodes.update(observation)
        left = [i for i in range(memory.num_objects) if i not in memory.observed]
        if not left or observation.budget_left == 0:
            return PolicyAction(action="stop")
        return PolicyAction(action="act", object_id=rng.choice(left))

    async def predict(self, end: EpisodeEnd) -> PolicyPrediction:
        memory = self.episodes.pop(end.episode_id)
        self._rngs.pop(end.episode_id, None)
        return PolicyPrediction(edges=observed_edges(memory.observed) if memory else [])


def main() -> None:
    parser = arguments(__doc__ or "")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    run(protocol_app(RandomPolicy(args.seed)), args.host, args.port)


if __name__ == "__main__":
    main()
