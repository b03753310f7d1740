"""Robot sessions: the test-time loop of the paper (docs/reference.md, Test-time adaptation) for a
robot's own stack, kept in Redis.

A session stores what inference needs without the clouds (features, R^b, centres, scales) plus the
current belief and the observed rows, under an idle TTL; so it survives a restart of the service
and keeps answering with the model version it started with. The rule is ``adaptation.decide``.

Keys: ``ifr:model:session:{<id>}`` (hash: ``meta`` JSON; ``scene``, codec bytes of what never changes
after creation: features, R^b, centres, scales; ``belief``, codec bytes, rewritten with ``meta`` on each
observation); one hash tag, so one slot on a cluster. A session stored before the split (one ``arrays``
field holding all five) is read as it is and rewritten in the new layout on its next observation.

Updates are optimistic: an observation reads the session, computes the posterior, and writes only if
``meta`` is still what it read (a compare-and-set in one script, ``_SAVE_IF``); otherwise another
update landed first, and this one starts again from what that one wrote. Two round trips to Redis
per observation (read, write), where a lock took four; and a replica keeps the scenes of the sessions
it served (they never change), so its reads fetch only ``meta`` and ``belief``.
"""

from __future__ import annotations

import json
import time
import uuid
from collections import OrderedDict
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
_SCENES_KEPT = 512  # sessions whose scene a replica keeps decoded (~60 kB each at 70 objects)
_ATTEMPTS = 50  # optimistic rounds before an observation gives up (each round lost means one landed)

# KEYS[1] the session; ARGV: the meta read, the TTL, whether to drop the legacy field, field/value pairs.
# -> 1 written, 0 meta changed since it was read (another update landed), -1 the session is gone.
_SAVE_IF = """
local meta = redis.call('HGET', KEYS[1], 'meta')
if not meta then return -1 end
if meta ~= ARGV[1] then return 0 end
redis.call('HSET', KEYS[1], unpack(ARGV, 4))
if ARGV[3] == '1' then redis.call('HDEL', KEYS[1], 'arrays') end
redis.call('EXPIRE', KEYS[1], ARGV[2])
return 1
"""


def session_key(session_id: str) -> str:
    return f"ifr:model:session:{{{session_id}}}"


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
    stored_meta: bytes = b""  # ``meta`` as read: an update writes only if it is still this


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
        self._scenes: OrderedDict[str, EncodedScene] = OrderedDict()  # session id -> its scene, LRU

    def _keep_scene(self, session_id: str, scene: EncodedScene) -> None:
        self._scenes[session_id] = scene
        self._scenes.move_to_end(session_id)
        while len(self._scenes) > _SCENES_KEPT:
            self._scenes.popitem(last=False)

    @staticmethod
    def _fields(session: Session, *, scene: bool) -> dict[FieldT, EncodableT]:
        """What a save writes; ``scene=False``: only what an observation changes (meta, belief)."""
        fields: dict[FieldT, EncodableT] = {
            "meta": json.dumps(asdict(session.record)),
            "belief": pack({"belief": session.belief}),
        }
        if scene:
            encoded = session.scene
            arrays = {"feats": encoded.feats, "binary_prior": encoded.binary_prior}
            fields["scene"] = pack({**arrays, "centres": encoded.centres, "scales": encoded.scales})
        return fields

    async def _save_new(self, session: Session) -> None:
        key = session_key(session.record.session_id)
        async with self.redis.pipeline(transaction=True) as pipe:
            pipe.hset(key, mapping=self._fields(session, scene=True))
            pipe.expire(key, self.ttl_s)
            await pipe.execute()
        self._keep_scene(session.record.session_id, session.scene)

    async def _save_if_unchanged(self, session: Session) -> bool:
        """Write what an observation changed if nobody else wrote since ``session`` was read (False:
        somebody did); a session in the layout before the split is written whole."""
        pairs = [x for kv in self._fields(session, scene=session.legacy).items() for x in kv]
        key = session_key(session.record.session_id)
        args = [session.stored_meta, self.ttl_s, "1" if session.legacy else "0", *pairs]
        written = await self.redis.eval(_SAVE_IF, 1, key, *args)  # type: ignore[misc]
        if written == -1:
            raise ApiError(404, "unknown_session", f"no session {session.record.session_id!r} (it may have expired)")
        return bool(written == 1)

    async def _load(self, session_id: str, principal: Principal, *, touch: bool = True) -> Session:
        """The session (404 if gone or another's); ``touch`` refreshes its idle TTL (a caller that
        saves it next need not)."""
        key = session_key(session_id)
        kept = self._scenes.get(session_id)
        if kept is not None:  # its scene never changes: read only what observations change
            meta, belief_blob = await self.redis.hmget(key, ["meta", "belief"])
            if belief_blob is None and meta is not None:  # rewritten in the old layout elsewhere: read it all
                self._scenes.pop(session_id, None)
                return await self._load(session_id, principal, touch=touch)
            blobs = [belief_blob] if belief_blob is not None else []
        else:
            meta, scene_blob, belief_blob, legacy = await self.redis.hmget(key, ["meta", "scene", "belief", _LEGACY])
            if scene_blob is not None and belief_blob is not None:
                blobs = [scene_blob, belief_blob]
            else:
                blobs = [legacy] if legacy is not None else []
        if meta is None or not blobs:
            self._scenes.pop(session_id, None)
            raise ApiError(404, "unknown_session", f"no session {session_id!r} (it may have expired)")
        record = SessionRecord(**json.loads(meta))
        if not may_access(principal, record.owner):
            raise ApiError(404, "unknown_session", f"no session {session_id!r} (it may have expired)")
        arrays = {name: value for blob in blobs for name, value in unpack(_bytes(blob)).items()}
        scene = kept if kept is not None else self._scene_of(arrays)
        is_legacy = kept is None and len(blobs) == 1
        if not is_legacy:
            self._keep_scene(session_id, scene)
        if touch:
            await self.redis.expire(key, self.ttl_s)
        return Session(record, scene, arrays["belief"], legacy=is_legacy, stored_meta=_bytes(meta))

    @staticmethod
    def _scene_of(arrays: dict[str, np.ndarray]) -> EncodedScene:
        return EncodedScene(arrays["feats"], arrays["binary_prior"], arrays["centres"], arrays["scales"])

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
        await self._save_new(session)
        return self.state(session)

    async def get(self, session_id: str, principal: Principal) -> SessionState:
        return self.state(await self._load(session_id, principal))

    async def delete(self, session_id: str, principal: Principal) -> None:
        await self._load(session_id, principal)
        await self.redis.delete(session_key(session_id))
        self._scenes.pop(session_id, None)

    async def observe(self, session_id: str, principal: Principal, obs: Observation) -> SessionState:
        """Write the observed row, rerun SR-Posterior-Net with the session's own version, decide.
        Two robots' posts to one session never drop each other's row: the one that finds the session
        changed under it starts again from what the other wrote (module docstring)."""
        for _ in range(_ATTEMPTS):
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
            if await self._save_if_unchanged(session):
                return self.state(session)
        raise ApiError(409, "concurrent_updates", f"session {session_id!r} kept changing under this observation; retry")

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
