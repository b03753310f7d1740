"""The Interaction-Exploration baseline learns change sets from replay written by real env episodes
(read back through env's replay API), and saves and loads what it learnt."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from sklearn.metrics import roc_auc_score

from services.common.clients.env import EnvClient
from services.reproduce import interaction_exploration as ie
from tests.model._env_data import play_episodes, small_scenes


def test_trains_on_replay_and_ranks_true_responders_first(start_service, tokens, tmp_path: Path) -> None:  # noqa: ANN001
    env_service = start_service("env")
    with EnvClient(env_service.url, tokens["evaluator"]) as env:
        scene_ids = sorted(small_scenes(env, 3))  # training_scenes orders scenes by id
        play_episodes(env, "ie-test", scene_ids, negatives=6)  # every trigger row and some background rows
        records = list(env.iter_replay("ie-test", limit=7))  # as the tables read it: env's API, several pages
        scenes = ie.training_scenes(records, env)
        assert [len(s.rows) for s in scenes] == [
            len({r.object_id for r in records if r.scene_id == i}) for i in scene_ids
        ]
        net, losses = ie.train(scenes, ie.IEConfig(epochs=30, seed=0), progress=lambda _line: None)
        assert losses[-1] < losses[0] / 2
        ie.save(net, ie.IEConfig(epochs=30), tmp_path / "ie.safetensors")
        beliefs = ie.IEBeliefs(ie.load(tmp_path / "ie.safetensors"), env)
        scores, labels = [], []
        for scene, scene_id in zip(scenes, scene_ids, strict=True):
            with torch.inference_mode():
                expected = torch.sigmoid(net(scene.xyz, scene.centres, scene.scales)).numpy()
            prior = beliefs.prior(scene_id, scene.xyz.shape[0])
            np.testing.assert_allclose(prior, expected, atol=1e-5)  # loaded == trained
            scores.append(prior[scene.rows.numpy()].ravel())
            labels.append(scene.targets.numpy().ravel() > 0.5)
            # an observation overwrites its row exactly
            updated = beliefs.update(scene_id, {0: [1]}, prior.shape[0])
            assert updated[0].tolist() == [float(j == 1) for j in range(prior.shape[0])]
        # the rows it was trained on: true responders ranked above the rest
        assert roc_auc_score(np.concatenate(labels), np.concatenate(scores)) > 0.8
