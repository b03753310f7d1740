"""Where a method's belief comes from: the model service (R^s and the posterior, or R^b with the
observed rows written in), nothing at all (Random: only what was observed), or the
Interaction-Exploration baseline's own network. One small interface, so the episode loop is shared.

Model requests pin the method's model version, so a promotion during a run never mixes versions.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from services.common.adaptation import DECISION_THRESHOLD, write_observations
from services.common.clients.episode import Observed
from services.common.clients.model import ModelClient
from services.common.http_client import Call
from services.common.schemas.models import (
    EdgeInit,
    Observation,
    PosteriorRequest,
    PosteriorResponse,
    PriorRequest,
    PriorResponse,
)


def observed_rows(observed: Observed, n: int) -> dict[int, np.ndarray]:
    rows = {}
    for i, changed in observed.items():
        row = np.zeros(n, dtype=np.float32)
        row[list(changed)] = 1.0
        rows[i] = row
    return rows


class Beliefs(Protocol):
    def prior(self, scene_id: str, num_objects: int) -> np.ndarray: ...

    def update(self, scene_id: str, observed: Observed, num_objects: int) -> np.ndarray: ...


class ModelBeliefs:
    """R^s then the SR posterior (``kind="posterior"``), or R^b with rows written in (``"binary_prior"``,
    Abla-NoScenePrior), from one pinned model version of the model service."""

    def __init__(
        self, client: ModelClient, version: str | None, kind: str, edge_init: dict[str, object] | None = None
    ) -> None:
        self.client = client
        self.version = version
        self.kind = kind
        self.edge_init = EdgeInit.model_validate(edge_init) if edge_init else None
        self._binary: dict[str, np.ndarray] = {}
        self.trained: bool | None = None
        self.served_version: str | None = None

    def priors(self, scene_id: str) -> PriorResponse:
        body = PriorRequest(scene_id=scene_id, model_version=self.version, edge_init=self.edge_init)
        answer = self.client.call(Call("POST", "/v1/priors", PriorResponse, body, arrays=True))
        self.trained, self.served_version = answer.trained, answer.model_version
        return answer

    def prior(self, scene_id: str, num_objects: int) -> np.ndarray:
        answer = self.priors(scene_id)
        if self.kind == "binary_prior":
            self._binary[scene_id] = np.asarray(answer.binary_prior, dtype=np.float32)
            return self._binary[scene_id]
        return np.asarray(answer.scene_prior, dtype=np.float32)

    def update(self, scene_id: str, observed: Observed, num_objects: int) -> np.ndarray:
        if self.kind == "binary_prior":
            return write_observations(self._binary[scene_id], observed_rows(observed, num_objects))
        body = PosteriorRequest(
            scene_id=scene_id,
            model_version=self.version,
            edge_init=self.edge_init,
            tau=DECISION_THRESHOLD,
            observed=[Observation(object_id=i, changed=list(c)) for i, c in observed.items()],
        )
        answer = self.client.call(Call("POST", "/v1/posteriors", PosteriorResponse, body, arrays=True))
        return np.asarray(answer.posterior, dtype=np.float32)


class ObservedOnly:
    """No model: every entry is 0 until its row is observed (the Random baseline)."""

    def prior(self, scene_id: str, num_objects: int) -> np.ndarray:
        return np.zeros((num_objects, num_objects), dtype=np.float32)

    def update(self, scene_id: str, observed: Observed, num_objects: int) -> np.ndarray:
        return write_observations(self.prior(scene_id, num_objects), observed_rows(observed, num_objects))
