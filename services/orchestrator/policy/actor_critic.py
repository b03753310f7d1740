"""The exploration policy of the paper (docs/reference.md, Exploration policy): a 3-layer GCN trunk
(hidden 32) over the current belief graph, a per-object logit from MLP([h_i, mean_k h_k]) -> 16 -> 4 -> 1,
a stop logit from MLP([mean h, mean h]), a softmax over N + 1 masked to the untouched objects (stop
always allowed), and a value head on mean h.

Node inputs are what the belief gives (row and column statistics, the diagonal, touched) plus the
encoder's per-object features, zero-padded or cut to ``feat_dim`` (the encoder is retrained every loop,
so its features change meaning anyway; a fixed width keeps one policy across net presets).
Scenes of different sizes are padded to the largest in a batch; pads have no edges and no actions.
Each GCN layer adds a self term (``own``), so a node keeps its identity on a dense graph.
The networks never see numpy: ``collate`` converts once.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import Tensor, nn
from torch.distributions import Categorical

from services.nets.gcn import GCNLayer, gcn_norm

STOP = -1  # the stop action in transitions; the networks put it at index M (after the padded objects)
BELIEF_STATS = 8  # row max/mean/uncertainty, column max/mean/uncertainty, diagonal, touched
MASKED_LOGIT = -1e8  # finite, so a masked entry has probability 0 and the entropy stays a number


@dataclass(frozen=True)
class PolicyConfig:
    hidden: int = 32
    """GCN trunk width (3 layers)."""
    feat_dim: int = 64
    """encoder features per object after padding / cutting."""
    head_hidden: tuple[int, int] = (16, 4)
    """per-object and stop MLP widths before the final logit."""

    @property
    def in_dim(self) -> int:
        return BELIEF_STATS + self.feat_dim

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class BeliefState:
    """What the policy sees before a decision: belief [N, N] in [0, 1], touched bool [N], features [N, F]."""

    belief: np.ndarray
    touched: np.ndarray
    features: np.ndarray | None


@dataclass(frozen=True)
class Batch:
    x: Tensor  # [B, M, in_dim] node inputs
    norm: Tensor  # [B, M, M] GCN propagation matrix
    node_mask: Tensor  # [B, M] real objects
    action_mask: Tensor  # [B, M + 1] allowed actions (untouched objects, stop)


def node_inputs(state: BeliefState, feat_dim: int) -> np.ndarray:
    """[N, BELIEF_STATS + feat_dim] float32 inputs of one scene."""
    b = np.asarray(state.belief, dtype=np.float32)
    unsure = np.minimum(b, 1.0 - b)
    stats = [b.max(1), b.mean(1), unsure.max(1), b.max(0), b.mean(0), unsure.max(0), np.diag(b), state.touched]
    feats = np.zeros((b.shape[0], feat_dim), dtype=np.float32)
    if state.features is not None:
        width = min(feat_dim, state.features.shape[1])
        feats[:, :width] = state.features[:, :width]
    return np.concatenate([np.stack(stats, 1).astype(np.float32), feats], axis=1)


def collate(states: list[BeliefState], feat_dim: int) -> Batch:
    """Pad B scenes to M = max N. Edges: the symmetrised belief (a relation informs both ends)."""
    m = max(s.belief.shape[0] for s in states)
    x = torch.zeros(len(states), m, BELIEF_STATS + feat_dim)
    weights = torch.zeros(len(states), m, m)
    node_mask = torch.zeros(len(states), m, dtype=torch.bool)
    action_mask = torch.zeros(len(states), m + 1, dtype=torch.bool)
    for k, state in enumerate(states):
        n = state.belief.shape[0]
        x[k, :n] = torch.from_numpy(node_inputs(state, feat_dim))
        belief = torch.from_numpy(np.asarray(state.belief, dtype=np.float32))
        weights[k, :n, :n] = 0.5 * (belief + belief.T)
        node_mask[k, :n] = True
        action_mask[k, :n] = torch.from_numpy(~np.asarray(state.touched, dtype=bool))
    action_mask[:, m] = True
    return Batch(x, gcn_norm(weights), node_mask, action_mask)


def action_index(actions: list[int], batch: Batch) -> Tensor:
    """Transition actions (object id or STOP) as indices into the batch's M + 1 logits."""
    m = batch.action_mask.shape[1] - 1
    return torch.tensor([m if a == STOP else a for a in actions], dtype=torch.long)


def _mlp(widths: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(widths[:-1], widths[1:], strict=True):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers[:-1])  # no ReLU after the output


class ActorCritic(nn.Module):
    """forward(batch) -> (masked logits [B, M + 1], value [B]); stop is the last logit."""

    def __init__(self, config: PolicyConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or PolicyConfig()
        widths = (c.in_dim, c.hidden, c.hidden, c.hidden)
        self.gcn = nn.ModuleList([GCNLayer(a, b) for a, b in zip(widths[:-1], widths[1:], strict=True)])
        # a self term per layer (like SR-Net's self branch): over a dense belief graph, propagation alone
        # averages every node towards the mean and the per-object logits become equal
        self.own = nn.ModuleList([nn.Linear(a, b, bias=False) for a, b in zip(widths[:-1], widths[1:], strict=True)])
        self.object_head = _mlp((2 * c.hidden, *c.head_hidden, 1))
        self.stop_head = _mlp((2 * c.hidden, *c.head_hidden, 1))
        self.value_head = _mlp((c.hidden, c.head_hidden[0], 1))

    def forward(self, batch: Batch) -> tuple[Tensor, Tensor]:
        h = batch.x
        for layer, own in zip(self.gcn, self.own, strict=True):
            h = torch.relu(layer(h, norm=batch.norm) + own(h))
        mask = batch.node_mask.unsqueeze(-1).float()
        mean_h = (h * mask).sum(1) / mask.sum(1).clamp(min=1.0)  # [B, hidden]
        per_object = self.object_head(torch.cat([h, mean_h.unsqueeze(1).expand_as(h)], -1)).squeeze(-1)
        stop = self.stop_head(torch.cat([mean_h, mean_h], -1))
        logits = torch.cat([per_object, stop], -1)
        masked = torch.where(batch.action_mask, logits, torch.full_like(logits, MASKED_LOGIT))
        return masked, self.value_head(mean_h).squeeze(-1)

    def get_action_and_value(self, batch: Batch, action: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """CleanRL's interface: (action index, log-prob, entropy, value), one masking for all uses."""
        logits, value = self(batch)
        dist = Categorical(logits=logits)
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action), dist.entropy(), value


@dataclass(frozen=True)
class Decision:
    action: int  # object id or STOP
    logprob: float
    value: float


def act(
    policy: ActorCritic,
    state: BeliefState,
    rng: np.random.Generator,
    *,
    epsilon: float = 0.0,
    forced: int | None = None,
) -> Decision:
    """One decision from the masked policy, sampled with ``rng`` (so a replay of the same seeds gives
    the same choices); with probability ``epsilon`` a uniformly random allowed action instead (the
    release's 10 %); ``forced`` scores a given action (a resumed episode's history). The log-prob is the
    policy's own masked one, as PPO's old probability."""
    batch = collate([state], policy.config.feat_dim)
    with torch.inference_mode():
        logits, value = policy(batch)
    probs = torch.softmax(logits[0].double(), -1).numpy()
    allowed = np.flatnonzero(batch.action_mask[0].numpy())
    n = state.belief.shape[0]
    if forced is not None:
        index = n if forced == STOP else forced
    elif epsilon > 0.0 and rng.random() < epsilon:
        index = int(rng.choice(allowed))
    else:
        index = int(rng.choice(len(probs), p=probs / probs.sum()))
    logprob = float(torch.log_softmax(logits[0], -1)[index])
    return Decision(STOP if index == n else index, logprob, float(value[0]))
