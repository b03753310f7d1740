"""``python -m services.policies.reference --port 9100 --model-url URL`` (with
``IFR_POLICY_MODEL_TOKEN`` set): our method
(Ours-Final) as a policy server. Beliefs come from the model service (R^s at step 0, then the SR
posterior with the observed rows, one pinned model version per episode); the next object is the shared
adaptation rule's (``services.common.adaptation.decide``: the paper's uncertainty rule); the predicted
graph is ``R > tau``. With ``--stop-threshold 0`` (the default, as in the paper's fixed-budget tables)
it spends the whole budget; ``0.05`` is the paper's stop rule.

The token is a participant token (``IFR_POLICY_MODEL_TOKEN``): the policy gets nothing a participant
could not get."""

from __future__ import annotations

import asyncio
import os
from collections.abc import Awaitable, Callable
from typing import TypeVar

import numpy as np

from services.common.adaptation import DECISION_THRESHOLD, decide, final_graph
from services.common.clients.model import AsyncModelClient
from services.common.errors import ApiError
from services.common.policy_server import arguments, protocol_app, run
from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyObservation, PolicyPrediction
from services.policies.memory import EpisodeMemory, Episodes, graph_edges, observed_edges

T = TypeVar("T")
RATE_LIMIT_RETRIES = 4


async def _within_rate_limit(call: Callable[[], Awaitable[T]]) -> T:
    """The model service limits a participant token's requests (429): wait a little and retry, a few
    times; the evaluator's per-call timeout bounds the whole."""
    for attempt in range(RATE_LIMIT_RETRIES):
        try:
            return await call()
        except ApiError as exc:
            if exc.status != 429 or attempt == RATE_LIMIT_RETRIES - 1:
                raise
            await asyncio.sleep(0.5 * (attempt + 1))
    raise AssertionError("unreachable")


class ReferencePolicy:
    name = "reference"
    description = "Ours-Final: model-service beliefs, the paper's uncertainty rule, graph R > tau"

    def __init__(self, model: AsyncModelClient, stop_threshold: float = 0.0, tau: float = DECISION_THRESHOLD) -> None:
        self.model = model
        self.stop_threshold = stop_threshold
        self.tau = tau
        self.episodes = Episodes()
        self._versions: dict[str, str] = {}

    async def _belief(self, episode_id: str, memory: EpisodeMemory) -> np.ndarray:
        if memory.scene is None:  # this process did not see step 0 (it restarted): observed rows only
            belief = np.zeros((memory.num_objects, memory.num_objects), dtype=np.float32)
            for i, changed in memory.observed.items():
                belief[i, changed] = 1.0
            return belief
        version = self._versions.get(episode_id)
        if not memory.observed:
            scene = memory.scene
            prior = await _within_rate_limit(lambda: self.model.prior(scene=scene, model_version=version))
            self._versions[episode_id] = prior.model_version
            return np.asarray(prior.scene_prior, dtype=np.float32)
        scene, observed = memory.scene, dict(memory.observed)
        answer = await _within_rate_limit(
            lambda: self.model.posterior(scene=scene, observed=observed, tau=self.tau, model_version=version)
        )
        self._versions[episode_id] = answer.model_version
        return np.asarray(answer.posterior, dtype=np.float32)

    async def act(self, observation: PolicyObservation) -> PolicyAction:
        memory = self.episodes.update(observation)
        belief = await self._belief(observation.episode_id, memory)
        touched = set(memory.observed)
        choice = decide(belief, touched, budget_left=observation.budget_left, stop_threshold=self.stop_threshold)
        if choice.stop or choice.next_object is None:
            return PolicyAction(action="stop")
        return PolicyAction(action="act", object_id=int(choice.next_object))

    async def predict(self, end: EpisodeEnd) -> PolicyPrediction:
        memory = self.episodes.pop(end.episode_id)
        if memory is None:
            return PolicyPrediction(edges=[])
        try:
            belief = await self._belief(end.episode_id, memory)
        except ApiError:
            return PolicyPrediction(edges=observed_edges(memory.observed))
        finally:
            self._versions.pop(end.episode_id, None)
        return PolicyPrediction(edges=graph_edges(final_graph(belief, self.tau)))


def main() -> None:
    parser = arguments(__doc__ or "")
    parser.add_argument("--model-url", default=os.environ.get("IFR_POLICY_MODEL_URL", os.environ.get("IFR_MODEL_URL")))
    parser.add_argument("--stop-threshold", type=float, default=0.0)
    parser.add_argument("--tau", type=float, default=DECISION_THRESHOLD)
    args = parser.parse_args()
    token = os.environ.get("IFR_POLICY_MODEL_TOKEN")  # not an argument: it would show in `ps`
    if not args.model_url or not token:
        parser.error("needs --model-url (or IFR_POLICY_MODEL_URL) and IFR_POLICY_MODEL_TOKEN (a participant token)")
    model = AsyncModelClient(args.model_url, token, timeout=60.0)
    run(protocol_app(ReferencePolicy(model, args.stop_threshold, args.tau)), args.host, args.port)


if __name__ == "__main__":
    main()
