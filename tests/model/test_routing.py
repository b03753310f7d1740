"""What a robot is served: a room type's specialist for its scenes, the default for the rest; every
promotion logged with who and why, and a rollback returning to the version before."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from services.common.clients.env import EnvClient
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.model.bundle import ModelBundle
from services.model.store import ModelStore, NothingToRollBack, VersionMeta
from services.nets.config import NetConfig


def _add(store: ModelStore, name: str, config: NetConfig, seed: int) -> None:
    meta = VersionMeta(version=name, trained=True, created_at=time.time(), config=config.to_dict())
    store.add(ModelBundle.random_init(config, seed=seed), meta)


def test_routes_the_log_and_rollbacks_in_the_store(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    for k, name in enumerate(["g1", "g2", "g3", "bath"]):
        _add(store, name, NetConfig.tiny(), k)
    store.promote("g1", by="ci", why="first")
    store.promote("g2", by="ci", why="better")
    store.promote("bath", room_type="bathroom", by="ci", why="specialist")
    store.promote("g3", by="ci", why="best")
    again = ModelStore(tmp_path)  # another replica, a restart
    assert again.promoted() == "g3" and again.routes() == {"bathroom": "bath"}
    assert again.serving_for("bathroom") == "bath" and again.serving_for("kitchen") == "g3"
    assert again.serving_for(None) == "g3"
    back = again.rollback(by="ops", why="g3 is worse on the robot")
    assert (back.version, back.previous, back.rollback, back.by) == ("g2", "g3", True, "ops")
    assert again.promoted() == "g2"
    assert again.rollback().version == "g1"  # a second rollback goes one further back
    with pytest.raises(NothingToRollBack):
        again.rollback()
    with pytest.raises(NothingToRollBack):
        again.rollback(room_type="bathroom")  # its specialist has no earlier version
    log = again.promotions()
    assert [(p.version, p.room_type, p.why) for p in log[:4]] == [
        ("g1", None, "first"),
        ("g2", None, "better"),
        ("bath", "bathroom", "specialist"),
        ("g3", None, "best"),
    ]


def test_a_scene_is_answered_by_its_room_types_specialist(start_service, service_env, env, tokens) -> None:
    config = NetConfig.tiny(n_points=2048)  # the env's clouds
    model = start_service(
        "model", extra_env={"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": '{"n_points": 2048}'}
    )
    store = ModelStore(Path(service_env["IFR_MODEL_STORE"]))
    _add(store, "bath-specialist", config, 5)
    admin = ModelClient(model.url, tokens["admin"])
    default = admin.models().serving
    admin.promote("bath-specialist", room_type="bathroom", why="test: bathroom specialist")
    with EnvClient(env.url, tokens["participant"]) as scenes:
        bathroom = next(iter(scenes.iter_scenes(split="test", room_type="bathroom"))).scene_id
        kitchen = next(iter(scenes.iter_scenes(split="test", room_type="kitchen"))).scene_id
        view = scenes.get_scene(kitchen)
    robot = ModelClient(model.url, tokens["participant"])
    routed = robot.prior(scene_id=bathroom)
    assert (routed.model_version, routed.route) == ("bath-specialist", "bathroom")
    other = robot.prior(scene_id=kitchen)
    assert (other.model_version, other.route) == (default, "default")
    inline = {"points": view.points, "centres": view.centres, "scales": view.scales}
    stated = robot.prior(scene={**inline, "room_type": "bathroom"})
    assert (stated.model_version, stated.route) == ("bath-specialist", "bathroom")
    assert robot.prior(scene=inline).route == "default"  # no room type: the default answers
    pinned = robot.prior(scene_id=bathroom, model_version=default)
    assert (pinned.model_version, pinned.route) == (default, "pinned")
    session = robot.create_session(scene_id=bathroom)
    assert (session.model_version, session.route) == ("bath-specialist", "bathroom")
    assert admin.models().routes == {"bathroom": "bath-specialist"}
    with pytest.raises(ApiError) as refused:
        robot.rollback(room_type="bathroom")
    assert refused.value.status == 403
    with pytest.raises(ApiError) as nothing:
        admin.rollback(room_type="bathroom")  # the specialist replaced no earlier one
    assert nothing.value.status == 409 and nothing.value.code == "nothing_to_roll_back"
    log = admin.promotions().items
    assert (log[0].version, log[0].room_type, log[0].by, log[0].why) == (
        "bath-specialist",
        "bathroom",
        "root",
        "test: bathroom specialist",
    )


def test_another_replica_follows_a_specialists_promotion(start_service, service_env, env, tokens) -> None:
    extra = {"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": '{"n_points": 2048}'}
    first, second = start_service("model", extra_env=extra), start_service("model", extra_env=extra)
    store = ModelStore(Path(service_env["IFR_MODEL_STORE"]))  # the replicas share it
    _add(store, "kitchen-specialist", NetConfig.tiny(n_points=2048), 7)
    ModelClient(first.url, tokens["admin"]).promote("kitchen-specialist", room_type="kitchen")
    with EnvClient(env.url, tokens["participant"]) as scenes:
        kitchen = next(iter(scenes.iter_scenes(split="test", room_type="kitchen"))).scene_id
    other = ModelClient(second.url, tokens["participant"])
    deadline = time.monotonic() + 30  # the replica looks every 2 s
    while other.models().routes != {"kitchen": "kitchen-specialist"} and time.monotonic() < deadline:
        time.sleep(0.2)
    assert other.prior(scene_id=kitchen).route == "kitchen"
