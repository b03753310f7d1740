"""Policy checkpoints: safetensors weights with the PolicyConfig in the metadata (no pickle), written
atomically (temp file + rename) so a crash never leaves half a checkpoint under the final name."""

from __future__ import annotations

import json
import os
from pathlib import Path

from safetensors import safe_open
from safetensors.torch import load_file, save_file

from services.orchestrator.policy.actor_critic import ActorCritic, PolicyConfig


def save_policy(agent: ActorCritic, path: Path, info: dict[str, object] | None = None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    metadata = {"ifr.policy_config": json.dumps(agent.config.to_dict()), "ifr.info": json.dumps(info or {})}
    save_file({k: v.contiguous() for k, v in agent.state_dict().items()}, str(tmp), metadata=metadata)
    os.replace(tmp, path)


def load_policy(path: Path) -> ActorCritic:
    with safe_open(str(path), framework="pt") as handle:
        metadata = handle.metadata() or {}
    raw = json.loads(metadata["ifr.policy_config"])
    hidden = tuple(int(w) for w in raw["head_hidden"])
    config = PolicyConfig(hidden=int(raw["hidden"]), feat_dim=int(raw["feat_dim"]), head_hidden=(hidden[0], hidden[1]))
    agent = ActorCritic(config)
    agent.load_state_dict(load_file(str(path)))
    return agent
