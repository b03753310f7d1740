"""A version's calibration is fitted on training-split scenes only and then applied to every answer,
against the real env and model services."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from services.cli import calibrate
from services.common.clients.env import EnvClient
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.common.schemas.models import CalibrationMap, CalibrationSet, CardUpdate, ValidationFigures
from services.stack.processes import wait_ready

TINY_2048 = {"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": '{"n_points": 2048}'}


@pytest.fixture
def services(start_service, tokens) -> Iterator[tuple[EnvClient, ModelClient]]:  # noqa: ANN001
    """The real env and a model service serving a tiny 2048-point random init, with admin clients."""
    env_service = start_service("env", wait=False)  # side by side, then waited for
    model_service = start_service("model", extra_env=TINY_2048, wait=False)
    for handle in (env_service, model_service):
        wait_ready(handle.url, timeout=120, pid=handle.pid, log_path=handle.log_path)
    with EnvClient(env_service.url, tokens["admin"]) as env, ModelClient(model_service.url, tokens["admin"]) as model:
        yield env, model


def test_a_fit_takes_training_scenes_only_and_serving_applies_it(services) -> None:
    env, model = services
    version = model.models().serving
    assert version is not None
    held = calibrate.validation_scenes(env, "bathroom", 2)
    assert len(held) == 2 and all(env.get_scene(s).split == "train" for s in held)
    test_scene = env.list_scenes(split="test", room_type="bathroom", limit=1).items[0].scene_id
    with pytest.raises(calibrate.NotTrainingSplit):
        calibrate.fit(env, model, version, [*held, test_scene], 0.2)  # a test scene never reaches a fit
    fitted = calibrate.fit(env, model, version, held, 0.2)
    assert fitted.scene_ids == held and set(fitted.prior.held_out) == {"identity", "temperature", "platt", "beta"}
    raw = np.asarray(model.prior(scene_id=test_scene, raw=True).scene_prior)
    body = CalibrationSet(
        prior=CalibrationMap(method="temperature", params=[3.0]),
        posterior=CalibrationMap(method="platt", params=[0.5, -1.0]),
        fitted_on=held,
    )
    model.update_card(version, CardUpdate(calibration=body))
    served = np.asarray(model.prior(scene_id=test_scene).scene_prior)
    expected = 1 / (1 + np.exp(-np.log(raw / (1 - raw)) / 3.0))
    np.testing.assert_allclose(served, expected, atol=1e-5)
    assert np.allclose(np.asarray(model.prior(scene_id=test_scene, raw=True).scene_prior), raw)
    card = next(m for m in model.models().items if m.version == version).card
    assert card is not None and card.calibration is not None and card.calibration.fitted_on == held

    # a beta map (three parameters) is set and served the same way; one that is not monotone is refused
    beta = body.model_copy(update={"prior": CalibrationMap(method="beta", params=[1.2, 0.4, -0.5])})
    model.update_card(version, CardUpdate(calibration=beta))
    q = np.clip(raw, 1e-6, 1 - 1e-6)
    expected = 1 / (1 + np.exp(-(1.2 * np.log(q) - 0.4 * np.log1p(-q) - 0.5)))
    np.testing.assert_allclose(np.asarray(model.prior(scene_id=test_scene).scene_prior), expected, atol=1e-5)
    with pytest.raises(ApiError) as refused:
        bad = body.model_copy(update={"prior": CalibrationMap(method="beta", params=[1.2, -0.4, -0.5])})
        model.update_card(version, CardUpdate(calibration=bad))
    assert refused.value.status == 422 and "monotone" in refused.value.message


def test_sessions_use_the_rule_the_card_chose_and_say_so(services) -> None:
    env, model = services
    version = model.models().serving
    assert version is not None
    held = calibrate.validation_scenes(env, "bathroom", 2)
    scene = env.list_scenes(split="test", room_type="bathroom", limit=1).items[0].scene_id
    assert model.create_session(scene_id=scene).rule == "uncertainty"  # no card figures: the paper's rule
    figures = ValidationFigures(
        scenes=held, budget_fraction=0.2, f1={"uncertainty": 0.4, "information_gain": 0.5}, rule="information_gain"
    )
    model.update_card(version, CardUpdate(validation=figures))
    chosen = model.create_session(scene_id=scene)
    assert chosen.rule == "information_gain"
    paper = model.create_session(scene_id=scene, rule="uncertainty")
    assert paper.rule == "uncertainty"
    belief = np.asarray(chosen.belief)
    gain = -(belief * np.log2(np.clip(belief, 1e-12, 1)) + (1 - belief) * np.log2(np.clip(1 - belief, 1e-12, 1)))
    assert chosen.next_object == int(np.argmax(gain.sum(axis=1)))  # nothing touched yet: the row entropy's argmax
