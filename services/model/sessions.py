"""Robot sessions: the test-time loop of the paper (docs/reference.md, Test-time adaptation) for a
robot's own stack, kept in Redis.

A session stores what inference needs without the clouds (features, R^b, centres, scales) plus the
current belief and the observed rows, under an idle TTL; so it survives a restart of the service
and keeps answering with the model version it started with. The rule is ``adaptation.decide``.

Keys: ``ifr:model:session:{<id>}`` (hash: ``meta`` JSON; ``scene``, codec bytes of what never changes
after creation: features, R^b, centres, scales; ``belief``, codec bytes, rewritten with ``meta`` on each
observation) and the lock that serialises its updates, ``ifr:model:session:{<id>}:lock``; one hash
tag, so one slot on a cluster. A session stored before the split (one ``arrays`` field holding all
five) is read as it is and rewritten in the new layout on its next observation.
"""

from __future__ import annotations

import json
import time
import uuid
from dataclasses import asdict, dataclass, field

import numpy as np
from redis.typing import EncodableT, FieldT

from services.common.adaptation import Rule, decide, final_graph, write_observations
from services.common.auth import Principal, may_access
from services.common.budget import interaction_budget
from services.common.codec import pack, unpack
from services.common.errors import ApiError
from services.common.redis_client import RedisClient
from services.common.schemas.models import Observation, SessionState
from services.model.serving import EncodedScene, LoadedModel, ModelServing

_LEGACY = "arrays"  # the field of the layout before the split (module docstring)


def session_key(session_id: str) -> str:
    """The session's hash; its lock is ``<this>:lock``, under the same hash tag (one slot)."""
    return f"ifr:model:session:{{{session_id}}}"


def lock_key(session_id: str) -> str:
    return session_key(session_id) + ":lock"


@dataclass
class SessionRecord:
    session_id: str
    owner: str
    model_version: str
    trained: bool
    budget: int | None
    stop_threshold: float
    tau: float
    created_at: float
    route: str = "default"  # which model answered at creation; the session keeps it
    rule: str = "uncertainty"  # which rule picks the next object (resolved at creation)
    touched: list[int] = field(default_factory=list)
    changed: list[list[int]] = field(default_factory=list)  # changed[k]: responders of touched[k]

    def observed_rows(self, n: int) -> dict[int, np.ndarray]:
        rows = {}
        for i, changed in zip(self.touched, self.changed, strict=True):
            row = np.zeros(n, dtype=np.float32)
            row[changed] = 1.0
            rows[i] = row
        return rows


@dataclass
class Session:
    record: SessionRecord
    scene: EncodedScene
    belief: np.ndarray
    legacy: bool = False  # stored in the layout before the split: the next save writes it whole


def _bytes(blob: bytes | str) -> bytes:
    return blob if isinstance(blob, bytes) else blob.encode()


def observation_problem(obs: Observation, n: int, where: str) -> ApiError | None:
    """A 422 naming the field when an observation names an object the scene does not have."""
    if obs.object_id >= n:
        message = f"object {obs.object_id} is not in this scene of {n} objects"
        return ApiError.for_field(422, "unknown_object", f"{where}.object_id", message)
    bad = [j for j in obs.changed if j < 0 or j >= n]
    if bad:
        message = f"objects {bad} are not in this scene of {n} objects"
        return ApiError.for_field(422, "unknown_object", f"{where}.changed", message)
    return None


class SessionStore:
    def __init__(self, redis: RedisClient, serving: ModelServing, ttl_s: int) -> None:
        self.redis = redis
        self.serving = serving
        self.ttl_s = ttl_s

    async def _save(self, session: Session, *, scene: bool = True) -> None:
        """Write the session; ``scene=False`` writes only what an observation changes (meta, belief)."""
        fields: dict[FieldT, EncodableT] = {
            "meta": json.dumps(asdict(session.record)),
            "belief": pack({"belief": session.belief}),
        }
        if scene:
            encoded = session.scene
            arrays = {"feats": encoded.feats, "binary_prior": encoded.binary_prior}
            fields["scene"] = pack({**arrays, "centres": encoded.centres, "scales": encoded.scales})
        key = session_key(session.record.session_id)
        async with self.redis.pipeline(transaction=True) as pipe:
            pipe.hset(key, mapping=fields)
            if scene:
                pipe.hdel(key, _LEGACY)
            pipe.expire(key, self.ttl_s)
            await pipe.execute()

    async def _load(self, session_id: str, principal: Principal, *, touch: bool = True) -> Session:
        """The session (404 if gone or another's); ``touch`` refreshes its idle TTL (a caller that
        saves it next need not)."""
        key = session_key(session_id)
        meta, scene_blob, belief_blob, legacy = await self.redis.hmget(key, ["meta", "scene", "belief", _LEGACY])
        if scene_blob is not None and belief_blob is not None:
            blobs = [scene_blob, belief_blob]
        else:
            blobs = [legacy] if legacy is not None else []
        if meta is None or not blobs:
            raise ApiError(404, "unknown_session", f"no session {session_id!r} (it may have expired)")
        record = SessionRecord(**json.loads(meta))
        if not may_access(principal, record.owner):
            raise ApiError(404, "unknown_session", f"no session {session_id!r} (it may have expired)")
        arrays = {name: value for blob in blobs for name, value in unpack(_bytes(blob)).items()}
        scene = EncodedScene(arrays["feats"], arrays["binary_prior"], arrays["centres"], arrays["scales"])
        if touch:
            await self.redis.expire(key, self.ttl_s)
        return Session(record, scene, arrays["belief"], legacy=len(blobs) == 1)

    async def create(
        self,
        principal: Principal,
        model: LoadedModel,
        scene: EncodedScene,
        prior: np.ndarray,
        *,
        route: str = "default",
        rule: str = "uncertainty",
        budget_spec: tuple[int | None, float | None],
        stop_threshold: float,
        tau: float,
    ) -> SessionState:
        n = scene.num_objects
        count, fraction = budget_spec
        budget = None
        if count is not None or fraction is not None:
            budget = interaction_budget(n, count=count, fraction=fraction)
        record = SessionRecord(
            session_id=str(uuid.uuid4()),
            owner=principal.subject,
            model_version=model.version,
            trained=model.trained,
            budget=budget,
            stop_threshold=stop_threshold,
            tau=tau,
            created_at=time.time(),
            route=route,
            rule=rule,
        )
        session = Session(record, scene, np.asarray(prior, dtype=np.float32))
        await self._save(session)
        return self.state(session)

    async def get(self, session_id: str, principal: Principal) -> SessionState:
        return self.state(await self._load(session_id, principal))

    async def delete(self, session_id: str, principal: Principal) -> None:
        await self._load(session_id, principal)
        await self.redis.delete(session_key(session_id))

    async def observe(self, session_id: str, principal: Principal, obs: Observation) -> SessionState:
        """Write the observed row, rerun SR-Posterior-Net with the session's own version, decide."""
        # one update at a time per session: two robots' posts must not drop each other's row
        lock = self.redis.lock(lock_key(session_id), timeout=30, blocking_timeout=30)
        async with lock:
            session = await self._load(session_id, principal, touch=False)  # the save below refreshes it
            record, n = session.record, session.scene.num_objects
            problem = observation_problem(obs, n, "observation")
            if problem is not None:
                raise problem
            if obs.object_id in record.touched:
                raise ApiError(409, "already_observed", f"object {obs.object_id} was already observed")
            if record.budget is not None and len(record.touched) >= record.budget:
                raise ApiError(409, "budget_exhausted", f"the budget of {record.budget} interactions is spent")
            model = await self.serving.model(record.model_version)
            record.touched.append(obs.object_id)
            record.changed.append(sorted(set(obs.changed)))
            observed = record.observed_rows(n)
            posterior = await self.serving.posterior(model, session.scene, observed)
            session.belief = write_observations(posterior, observed)
            await self._save(session, scene=session.legacy)
            return self.state(session)

    def state(self, session: Session) -> SessionState:
        record = session.record
        budget_left = None if record.budget is None else record.budget - len(record.touched)
        rule: Rule = "information_gain" if record.rule == "information_gain" else "uncertainty"
        decision = decide(
            session.belief, record.touched, budget_left=budget_left, stop_threshold=record.stop_threshold, rule=rule
        )
        return SessionState(
            session_id=record.session_id,
            owner=record.owner,
            model_version=record.model_version,
            route=record.route,
            trained=record.trained,
            num_objects=session.scene.num_objects,
            steps=len(record.touched),
            touched=list(record.touched),
            belief=session.belief,
            graph=final_graph(session.belief, record.tau),
            next_object=decision.next_object,
            rule=record.rule,
            stop=decision.stop,
            reason=decision.reason,
            uncertainty=decision.uncertainty,
            budget=record.budget,
            budget_left=budget_left,
            stop_threshold=record.stop_threshold,
            tau=record.tau,
            expires_at=time.time() + self.ttl_s,
        )
