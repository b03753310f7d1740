"""BR training on two Ray Train workers against one process: the same step, the same model."""

from __future__ import annotations

import numpy as np
import torch

from services.model.bundle import ModelBundle
from services.model.datasets import TrainingData, scene_steps
from services.model.parallel import first_step_gradients, train_br_parallel
from services.model.training import _br_loss
from services.nets.config import NetConfig
from tests.model._model_data import trajectory

TINY = NetConfig.tiny()


def tiny_data() -> TrainingData:
    return TrainingData.build(
        [trajectory(f"scene-{k}", n_objects=6 + k % 5, n_points=TINY.n_points, seed=k) for k in range(7)], TINY
    )


def test_two_workers_compute_the_gradient_of_one_process_on_the_whole_step(ray_cluster):
    data = tiny_data()
    seed = 3
    scenes = next(iter(scene_steps(data.scenes, 1, np.random.default_rng(seed))))
    whole = ModelBundle.random_init(TINY, seed=0)
    whole.br.train()
    total = sum(s.rows.numel() * s.n for s in scenes)
    _br_loss(whole, data.pool, scenes, "float32", torch.arange(total))
    expected = {n: p.grad for n, p in whole.br.named_parameters() if p.grad is not None}

    got = first_step_gradients(ModelBundle.random_init(TINY, seed=0), data, workers=2, seed=seed)

    assert set(got) == set(expected)
    # equal up to float rounding: 1e-4 of the largest gradient (a whole-batch step in float32 differs
    # from the split one by ~6e-5 of it, measured; normalising each worker's share on its own statistics,
    # ghost BatchNorm, differs by 1.7x of it), for every tensor, the biases before a BatchNorm included
    # (zero up to rounding in both)
    scale = max(float(g.abs().max()) for g in expected.values())
    for name, grad in expected.items():
        diff = float((got[name] - grad).abs().max())
        assert diff <= 1e-4 * scale, f"{name}: {diff:.2e} against a largest gradient of {scale:.2e}"
    assert any(float(g.abs().max()) > 0.1 * scale for n, g in got.items() if n.startswith("encoder.sa.0."))


def test_parallel_training_learns_and_reports_every_epoch(ray_cluster):
    data = tiny_data()
    bundle = ModelBundle.random_init(TINY, seed=0)
    before = {k: v.clone() for k, v in bundle.br.state_dict().items()}
    seen = []
    reports = train_br_parallel(bundle, data, workers=2, epochs=6, seed=1, lr=3e-3, on_epoch=seen.append)
    assert [r.epoch for r in reports] == [1, 2, 3, 4, 5, 6] and seen == reports
    assert reports[-1].loss < 0.8 * reports[0].loss
    after = bundle.br.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)  # the driver's bundle was updated
    assert bundle.trained
    assert type(bundle.br.encoder.sa[0].bns[0]) is torch.nn.BatchNorm1d  # plain again: servable
