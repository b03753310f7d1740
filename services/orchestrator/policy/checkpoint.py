"""Policy checkpoints: safetensors weights (and the optimizer's state, carried across loops) with the
PolicyConfig in the metadata (no pickle), written atomically (temp file + rename) so a crash never
leaves half a checkpoint under the final name."""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from services.orchestrator.policy.actor_critic import ActorCritic, PolicyConfig

_OPTIM = "optim."  # tensor names of the optimizer's per-parameter state: optim.<param index>.<name>


def save_policy(
    agent: ActorCritic,
    path: Path,
    info: dict[str, object] | None = None,
    optimizer: torch.optim.Optimizer | None = None,
) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    metadata = {"ifr.policy_config": json.dumps(agent.config.to_dict()), "ifr.info": json.dumps(info or {})}
    tensors = {k: v.contiguous() for k, v in agent.state_dict().items()}
    if optimizer is not None:
        for index, state in optimizer.state_dict()["state"].items():
            for name, value in state.items():
                tensors[f"{_OPTIM}{index}.{name}"] = torch.as_tensor(value).contiguous()
    save_file(tensors, str(tmp), metadata=metadata)
    os.replace(tmp, path)


def load_policy(path: Path) -> ActorCritic:
    with safe_open(str(path), framework="pt") as handle:
        metadata = handle.metadata() or {}
    raw = json.loads(metadata["ifr.policy_config"])
    hidden = tuple(int(w) for w in raw["head_hidden"])
    config = PolicyConfig(hidden=int(raw["hidden"]), feat_dim=int(raw["feat_dim"]), head_hidden=(hidden[0], hidden[1]))
    agent = ActorCritic(config)
    weights = {k: v for k, v in load_file(str(path)).items() if not k.startswith(_OPTIM)}
    agent.load_state_dict(weights)
    return agent


def load_optimizer_state(path: Path, optimizer: torch.optim.Optimizer) -> None:
    """Restore the optimizer state saved with the policy at ``path`` (a checkpoint without one: unchanged)."""
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in load_file(str(path)).items():
        if key.startswith(_OPTIM):
            index, name = key[len(_OPTIM) :].split(".", 1)
            state.setdefault(int(index), {})[name] = value
    if state:
        optimizer.load_state_dict({"state": state, "param_groups": optimizer.state_dict()["param_groups"]})
