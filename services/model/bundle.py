"""A model version: config, BR-Prior-Net and SR-Net weights, and metadata, saved atomically.

On disk: weights.safetensors (keys "br.*", "sr.*"), config.json, meta.json. Never pickle or
torch.save: a model store must not be able to run code when it is loaded.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from services.nets.br_prior import BRPriorNet
from services.nets.config import NetConfig
from services.nets.sr_net import SRNet

WEIGHTS, CONFIG, META = "weights.safetensors", "config.json", "meta.json"


@dataclass
class ModelBundle:
    config: NetConfig
    br: BRPriorNet
    sr: SRNet
    version: str
    trained: bool
    extra: dict[str, Any] = field(default_factory=dict)
    """free-form metadata kept in meta.json (e.g. the job that trained it)."""

    @classmethod
    def random_init(cls, config: NetConfig | None = None, seed: int = 0) -> ModelBundle:
        """Randomly initialised networks (deterministic in seed; the global RNG is left untouched)."""
        config = config or NetConfig()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            br, sr = BRPriorNet(config), SRNet(config)
        br.eval()
        sr.eval()
        return cls(config=config, br=br, sr=sr, version="random-init", trained=False)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Flat tensors for safetensors: "br.<name>" and "sr.<name>", contiguous copies."""
        out = {f"br.{k}": v.detach().contiguous().clone() for k, v in self.br.state_dict().items()}
        out.update({f"sr.{k}": v.detach().contiguous().clone() for k, v in self.sr.state_dict().items()})
        return out


def save_bundle(bundle: ModelBundle, directory: Path) -> None:
    """Write the bundle to `directory` atomically: a temp dir beside it, then os.replace.

    Readers never see a half-written version. An existing directory is swapped out and removed.
    """
    directory = Path(directory)
    directory.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{directory.name}.tmp-", dir=directory.parent))
    try:
        save_file(bundle.state_dict(), str(tmp / WEIGHTS))
        (tmp / CONFIG).write_text(json.dumps(bundle.config.to_dict(), indent=2))
        meta = {"version": bundle.version, "trained": bundle.trained, "saved_at": time.time(), **bundle.extra}
        (tmp / META).write_text(json.dumps(meta, indent=2))
        for name in (WEIGHTS, CONFIG, META):
            with open(tmp / name, "rb") as fh:
                os.fsync(fh.fileno())
        if directory.exists():
            # os.replace cannot overwrite a non-empty directory: move the old one aside first.
            old = Path(tempfile.mkdtemp(prefix=f".{directory.name}.old-", dir=directory.parent))
            os.replace(directory, old / "v")
            os.replace(tmp, directory)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, directory)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def networks_from(config: NetConfig, tensors: dict[str, torch.Tensor]) -> tuple[BRPriorNet, SRNet]:
    """BR-Prior-Net and SR-Net in eval mode from a state_dict() of a bundle (float32). Strict on keys."""
    tensors = {k: v.float() if v.is_floating_point() else v for k, v in tensors.items()}
    br, sr = BRPriorNet(config), SRNet(config)
    br.load_state_dict({k[3:]: v for k, v in tensors.items() if k.startswith("br.")}, strict=True)
    sr.load_state_dict({k[3:]: v for k, v in tensors.items() if k.startswith("sr.")}, strict=True)
    br.eval()
    sr.eval()
    return br, sr


def load_bundle(directory: Path) -> ModelBundle:
    """Read a bundle written by save_bundle; networks come back in eval mode. Strict on keys."""
    directory = Path(directory)
    config = NetConfig.from_dict(json.loads((directory / CONFIG).read_text()))
    meta = json.loads((directory / META).read_text())
    br, sr = networks_from(config, load_file(str(directory / WEIGHTS)))
    extra = {k: v for k, v in meta.items() if k not in ("version", "trained", "saved_at")}
    return ModelBundle(config, br, sr, str(meta["version"]), bool(meta["trained"]), extra)
