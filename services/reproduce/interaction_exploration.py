"""The Interaction-Exploration baseline, as the IFR-Explore paper adapts it: a PointNet++ + MLP that
predicts, for each object, the set of objects its interaction changes.

Our adaptation (the paper gives no architecture beyond that sentence): object i's change set is
predicted entry by entry, p_ij = MLP([f_i, f_j, c_j - c_i, ||c_j - c_i||, log s_i, log s_j, 1(i == j)]),
with f a PointNet++ feature of the unit cloud (sub-sampled to 256 points and a narrow encoder, so it
trains in minutes on a CPU). Unlike SR-Net there is no message passing between objects and no posterior:
an observation only writes its own row. At test time it touches the object most likely to change
something (the original agent seeks successful interactions), and the unobserved rows are p > 0.5.
Trained on the same replay records (rows revealed in training scenes) with BCE, positives weighted 5.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import Tensor, nn

from services.common.adaptation import write_observations
from services.common.clients.env import EnvClient
from services.common.replay import ReplayRecord, group_trajectories
from services.nets.config import NetConfig
from services.nets.pointnet2 import Neighbourhoods, PointNet2Encoder, build_neighbourhoods
from services.reproduce.beliefs import Observed, observed_rows

IE_POINTS = 256
PAIR_INPUTS = 7  # relative centre (3), distance, two log scales, same-object bit


@dataclass(frozen=True)
class IEConfig:
    epochs: int = 6
    lr: float = 3e-3
    weight_decay: float = 1e-4
    pos_weight: float = 5.0
    hidden: int = 32
    seed: int = 0
    threads: int = 1
    scenes_per_batch: int = 4


def encoder_config() -> NetConfig:
    return NetConfig.tiny(n_points=IE_POINTS, sa_npoints=(64, 16, 4, 1), sa_nsample=16)


def subsample(points: np.ndarray) -> Tensor:
    """[N, P, 3] -> [N, 256, 3]: every (P / 256)-th point (the clouds are FPS-refined, so a stride keeps
    their spread)."""
    stride = max(1, points.shape[1] // IE_POINTS)
    return torch.from_numpy(np.ascontiguousarray(points[:, ::stride][:, :IE_POINTS], dtype=np.float32))


class InteractionExplorationNet(nn.Module):
    """forward(xyz [N, 256, 3], centres [N, 3], scales [N]) -> logits [N, N] (row i: i's change set)."""

    def __init__(self, hidden: int = 32) -> None:
        super().__init__()
        self.config = encoder_config()
        self.encoder = PointNet2Encoder(self.config)
        f = self.config.feat_dim
        self.head = nn.Sequential(
            nn.Linear(2 * f + PAIR_INPUTS, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden // 2),
            nn.ReLU(),
            nn.Linear(hidden // 2, 1),
        )

    def forward(self, xyz: Tensor, centres: Tensor, scales: Tensor, nbhd=None) -> Tensor:  # noqa: ANN001
        return self.pairs(self.encoder(xyz, nbhd), centres, scales)

    def pairs(self, feats: Tensor, centres: Tensor, scales: Tensor) -> Tensor:
        """feats [N, F] of one scene's objects -> logits [N, N]."""
        n = feats.shape[0]
        rel = centres[None, :, :] - centres[:, None, :]
        dist = rel.norm(dim=-1, keepdim=True)
        log_s = torch.log(scales.clamp_min(1e-4))
        pair = torch.cat(
            [
                feats[:, None, :].expand(n, n, -1),
                feats[None, :, :].expand(n, n, -1),
                rel,
                dist,
                log_s[:, None, None].expand(n, n, 1),
                log_s[None, :, None].expand(n, n, 1),
                torch.eye(n)[:, :, None],
            ],
            dim=-1,
        )
        return self.head(pair).squeeze(-1)


@dataclass
class TrainingScene:
    xyz: Tensor
    centres: Tensor
    scales: Tensor
    rows: Tensor  # [N] long: observed objects
    targets: Tensor  # [len(rows), N] float 0/1


def training_scenes(records: list[ReplayRecord], env: EnvClient) -> list[TrainingScene]:
    """Per training scene, every row the replay revealed (all episodes of the scene pooled)."""
    by_scene: dict[str, dict[int, ReplayRecord]] = {}
    for (scene_id, _episode), trajectory in group_trajectories(records).items():
        for record in trajectory:
            by_scene.setdefault(scene_id, {})[record.object_id] = record
    scenes = []
    for scene_id in sorted(by_scene):
        view = env.get_scene(scene_id)
        rows = sorted(by_scene[scene_id])
        targets = np.stack([by_scene[scene_id][i].row() for i in rows]).astype(np.float32)
        scenes.append(
            TrainingScene(
                subsample(np.asarray(view.points)),
                torch.from_numpy(np.asarray(view.centres, dtype=np.float32)),
                torch.from_numpy(np.asarray(view.scales, dtype=np.float32)),
                torch.tensor(rows, dtype=torch.long),
                torch.from_numpy(targets),
            )
        )
    return scenes


def train(scenes: list[TrainingScene], config: IEConfig, progress=print) -> tuple[InteractionExplorationNet, list]:  # noqa: ANN001
    """BCE on the observed rows; a batch is ``scenes_per_batch`` scenes whose objects are encoded together,
    so BatchNorm's batch statistics are close to the running ones used at test time (with one scene per
    batch they are scene-relative and the trained net ranks worse in eval mode). Returns the net and the
    mean loss of each epoch."""
    if not scenes:
        raise ValueError("no replay records to train Interaction-Exploration on")
    torch.manual_seed(config.seed)
    # one thread: these are small ops, and intra-op threads on a shared 2-core machine cost ~10x
    torch.set_num_threads(config.threads)
    net = InteractionExplorationNet(config.hidden)
    nbhds = [build_neighbourhoods(s.xyz, net.config) for s in scenes]
    optimiser = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    loss_fn = nn.BCEWithLogitsLoss(pos_weight=torch.tensor(config.pos_weight))
    rng = np.random.default_rng(config.seed)
    losses = []
    for epoch in range(config.epochs):
        net.train()
        order = rng.permutation(len(scenes))
        batches = [order[k : k + config.scenes_per_batch] for k in range(0, len(order), config.scenes_per_batch)]
        total = 0.0
        for batch in batches:
            feats = net.encoder(
                torch.cat([scenes[k].xyz for k in batch]), Neighbourhoods.cat([nbhds[k] for k in batch])
            )
            parts = torch.split(feats, [scenes[k].xyz.shape[0] for k in batch])
            loss = torch.stack(
                [
                    loss_fn(net.pairs(f, scenes[k].centres, scenes[k].scales)[scenes[k].rows], scenes[k].targets)
                    for f, k in zip(parts, batch, strict=True)
                ]
            ).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach())
        losses.append(total / len(batches))
        progress(f"interaction-exploration epoch {epoch + 1}/{config.epochs}: loss {losses[-1]:.4f}")
    recalibrate_batch_norm(
        net,
        [torch.cat([scenes[k].xyz for k in b]) for b in batches],
        [Neighbourhoods.cat([nbhds[k] for k in b]) for b in batches],
    )
    return net, losses


@torch.no_grad()
def recalibrate_batch_norm(net: InteractionExplorationNet, batches: list[Tensor], nbhds: list[Neighbourhoods]) -> None:
    """Running BatchNorm statistics recomputed with the final weights (an equal-weight average over the
    training batches), so eval mode sees what training saw; the net is left in eval mode."""
    norms = [m for m in net.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    for bn in norms:
        bn.reset_running_stats()
        bn.momentum = None  # cumulative average
    net.train()
    for xyz, nbhd in zip(batches, nbhds, strict=True):
        net.encoder(xyz, nbhd)
    for bn in norms:
        bn.momentum = 0.1
    net.eval()


def save(net: InteractionExplorationNet, config: IEConfig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    save_file(
        {k: v.contiguous() for k, v in net.state_dict().items()}, str(tmp), metadata={"ie": json.dumps(asdict(config))}
    )
    tmp.replace(path)


def load(path: Path) -> InteractionExplorationNet:
    state = load_file(str(path))
    hidden = int(state["head.0.weight"].shape[0])
    net = InteractionExplorationNet(hidden)
    net.load_state_dict(state)
    net.eval()
    return net


class IEBeliefs:
    """Beliefs of the baseline: p_ij before any observation, observed rows written in after."""

    def __init__(self, net: InteractionExplorationNet, env: EnvClient) -> None:
        self.net = net
        self.env = env
        self._prior: dict[str, np.ndarray] = {}

    @torch.inference_mode()
    def prior(self, scene_id: str, num_objects: int) -> np.ndarray:
        view = self.env.get_scene(scene_id)
        xyz = subsample(np.asarray(view.points))
        centres = torch.from_numpy(np.asarray(view.centres, dtype=np.float32))
        scales = torch.from_numpy(np.asarray(view.scales, dtype=np.float32))
        self._prior[scene_id] = torch.sigmoid(self.net(xyz, centres, scales)).numpy()
        return self._prior[scene_id]

    def update(self, scene_id: str, observed: Observed, num_objects: int) -> np.ndarray:
        return write_observations(self._prior[scene_id], observed_rows(observed, num_objects))
