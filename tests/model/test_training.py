
import numpy as np
import pytest
import torch

from services.model.bundle import ModelBundle
from services.model.datasets import TrainingData, heldout_scenes, sr_batch
from services.model.training import EpochReport, train_br, train_sr
from services.nets.config import NetConfig
from tests.model._model_data import trajectory

TINY = NetConfig.tiny()


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny models are all per-op overhead: one intra-op thread avoids barrier waits on a busy machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def trajectories():
    return [trajectory(f"scene-{k}", n_objects=6 + k % 5, n_points=TINY.n_points, seed=k) for k in range(7)]


def test_heldout_scenes_are_deterministic_and_keep_a_scene_on_one_side(trajectories):
    ids = [t.scene_id for t in trajectories]
    held = heldout_scenes(ids)
    assert len(held) == 1 and set(held) <= set(ids)
    assert heldout_scenes(list(reversed(ids))) == held
    # a second episode of a held-out scene is held out with it, for BR and for SR
    k = ids.index(held[0])
    again = trajectory(held[0] + "/episode-2", len(trajectories[k].points), TINY.n_points, seed=k)
    data = TrainingData.build([*trajectories, again], TINY)
    assert [s.scene_id for s in data.held_scenes] == held
    assert [e.scene_id for e in data.held_episodes] == held * 2
    assert held[0] not in {s.scene_id for s in data.scenes} | {e.scene_id for e in data.episodes}


def test_identical_clouds_are_pooled_and_rows_of_a_scene_merged():
    first = trajectory("room", n_objects=5, n_points=TINY.n_points, seed=3)
    second = trajectory("room/episode-2", n_objects=5, n_points=TINY.n_points, seed=3)
    second.steps = second.steps[:1] + [(4, np.zeros(5, dtype=bool))]
    data = TrainingData.build([first, second], TINY)
    distinct = {c.tobytes() for c in first.points}
    assert data.pool.size == len(distinct)  # both episodes' clouds stored (and sampled) once
    (scene,) = data.scenes
    acted = sorted({i for i, _ in first.steps} | {4})
    assert scene.rows.tolist() == acted and len(data.episodes) == 2


def test_sr_batch_prefix_targets(trajectories):
    episode = TrainingData.build(trajectories[:1], TINY).episodes[0]
    written, supervised, rows_full = sr_batch(episode)
    m = len(trajectories[0].steps)
    assert written.shape == supervised.shape == (m, episode.n)
    assert not written[0].any() and supervised[0].sum() == m  # graph 0: SR-Prior, every row supervised
    assert written[m - 1].sum() == m - 1 and supervised[m - 1].sum() == 1
    assert torch.equal(rows_full[episode.rows], episode.obs)


def test_train_br_lowers_loss_and_is_deterministic(trajectories):
    seen: list[EpochReport] = []
    bundle = ModelBundle.random_init(TINY, seed=0)
    reports = train_br(bundle, trajectories, epochs=12, seed=1, batch_size=16, lr=3e-3, on_epoch=seen.append)
    assert [r.epoch for r in reports] == list(range(1, 13)) and seen == reports
    assert all(r.stage == "br" and r.epochs == 12 for r in reports)
    assert reports[-1].loss < 0.7 * reports[0].loss
    assert bundle.trained and not bundle.br.training
    again = train_br(ModelBundle.random_init(TINY, seed=0), trajectories, epochs=2, seed=1, batch_size=16, lr=3e-3)
    assert [r.loss for r in again] == [r.loss for r in reports[:2]]


def test_train_sr_lowers_loss(trajectories):
    bundle = ModelBundle.random_init(TINY, seed=0)
    train_br(bundle, trajectories, epochs=10, seed=1, batch_size=16, lr=3e-3)
    reports = train_sr(bundle, trajectories, epochs=20, seed=0, lr=3e-3)
    assert len(reports) == 20 and reports[0].stage == "sr"
    assert reports[-1].loss < 0.7 * reports[0].loss
    assert 0.0 <= reports[-1].heldout_precision <= 1.0 and 0.0 <= reports[-1].heldout_recall <= 1.0


def test_should_stop_ends_training_early(trajectories):
    bundle = ModelBundle.random_init(TINY, seed=0)
    assert train_br(bundle, trajectories, epochs=5, seed=0, should_stop=lambda: True) == []
    assert not bundle.trained
    calls = iter(range(1000))
    stop_after_one_epoch = lambda: next(calls) >= len(trajectories) - 1  # noqa: E731
    assert len(train_sr(bundle, trajectories, epochs=5, seed=0, should_stop=stop_after_one_epoch)) == 1


def test_paper_config_trains_one_step():
    cfg = NetConfig()
    traj = trajectory("big", n_objects=3, n_points=cfg.n_points, seed=0)
    bundle = ModelBundle.random_init(cfg)
    before = {k: v.clone() for k, v in bundle.br.state_dict().items()}
    reports = train_br(bundle, [traj], epochs=1, seed=0)
    assert len(reports) == 1 and np.isfinite(reports[0].loss)
    after = bundle.br.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_training_without_observations_is_an_error(trajectories):
    empty = [trajectory(f"e{k}", 4, TINY.n_points, k) for k in range(2)]
    for t in empty:
        t.steps = []
    with pytest.raises(ValueError, match="no observed rows"):
        train_br(ModelBundle.random_init(TINY), empty, epochs=1, seed=0)


def test_auto_precision_is_bfloat16_only_where_the_cpu_has_it_natively() -> None:
    from services.model.training import resolve_precision
    from services.nets.fast import bf16_supported

    assert resolve_precision("auto") == ("bfloat16" if bf16_supported() else "float32")
    assert resolve_precision("float32") == "float32" and resolve_precision("bfloat16") == "bfloat16"
    with pytest.raises(ValueError, match="precision must be one of"):
        resolve_precision("float16")
