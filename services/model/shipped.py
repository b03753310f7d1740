"""The trained models that ship with the repository, so a fresh install serves them instead of a random init.

    services/model/shipped/<name>/weights.safetensors   BR-Prior-Net and SR-Net, float16 ("br.*", "sr.*")
    services/model/shipped/<name>/config.json           the NetConfig
    services/model/shipped/<name>/card.json             version, created_at and the model card (ModelCard)

``<name>`` is ``default`` (the generalist: any scene) or a room type (its specialist: that room type's
scenes). A directory holding the three files itself is one default model.

``export`` writes it from a store version, deterministically (same version, same bytes: sorted keys,
no clock read); ``install`` adds it to an empty store as a version marked trained, with its card.
Without the directory nothing changes: a fresh store serves a random init (trained: false).

    python -m services.model.shipped VERSION [--store var/models] [--out DIR] [--data-version v1-seed0]
        [--training-command "..."] [--notes "..."]
    python -m services.model.shipped VERSION --store DIR --out DIR --refresh-card   # after `ifr model calibrate`
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from services.model.bundle import ModelBundle, networks_from
from services.model.store import ModelStore, VersionMeta
from services.nets.config import NetConfig

SHIPPED_DIR = Path(__file__).resolve().parent / "shipped"
WEIGHTS, CONFIG, CARD = "weights.safetensors", "config.json", "card.json"


def _half(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Floating tensors to float16 (integers, e.g. BN's num_batches_tracked, stay), sorted by key."""
    return {k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in sorted(tensors.items())}


def code_version() -> str | None:
    """The git commit of this checkout, or None outside one."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def export(store: ModelStore, version: str, out: Path, card: dict[str, Any]) -> dict[str, Any]:
    """Write ``version`` of ``store`` into ``out`` (replacing what is there); -> the card written."""
    meta = store.meta(version)
    bundle = store.load(version)
    full = {**(meta.card or {}), "heldout": {**meta.metrics, **(meta.card or {}).get("heldout", {})}}
    full.update({k: v for k, v in card.items() if v is not None})
    full["weights_dtype"] = "float16"
    out.mkdir(parents=True, exist_ok=True)
    save_file(_half(bundle.state_dict()), str(out / WEIGHTS))
    (out / CONFIG).write_text(json.dumps(bundle.config.to_dict(), indent=1, sort_keys=True) + "\n")
    record = {"version": version, "created_at": meta.created_at, "card": full}
    (out / CARD).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return full


def load(directory: Path) -> tuple[ModelBundle, dict[str, Any]]:
    """The shipped bundle (float32 networks in eval mode) and its card record."""
    config = NetConfig.from_dict(json.loads((directory / CONFIG).read_text()))
    record = json.loads((directory / CARD).read_text())
    br, sr = networks_from(config, load_file(str(directory / WEIGHTS)))
    return ModelBundle(config, br, sr, str(record["version"]), True, {"shipped": True}), record


def _complete(directory: Path) -> bool:
    return all((directory / name).exists() for name in (WEIGHTS, CONFIG, CARD))


def shipped_models(directory: Path | None) -> dict[str, Path]:
    """Route (``default`` or a room type) -> the directory of its shipped model."""
    if directory is None or not directory.is_dir():
        return {}
    if _complete(directory):
        return {"default": directory}
    return {d.name: d for d in sorted(directory.iterdir()) if d.is_dir() and _complete(d)}


def present(directory: Path | None) -> bool:
    return "default" in shipped_models(directory)


def install(store: ModelStore, directory: Path) -> str:
    """Add the shipped version to ``store`` (once: an existing version of that name is kept); -> its name."""
    bundle, record = load(directory)
    version = str(record["version"])
    if not store.exists(version):
        meta = VersionMeta(
            version=version,
            trained=True,
            created_at=float(record["created_at"]),
            config=bundle.config.to_dict(),
            metrics={k: float(v) for k, v in record["card"].get("heldout", {}).items()},
            card=record["card"],
        )
        store.add(bundle, meta)
    return version


CARRIED = ("calibration", "validation")  # card fields fitted after training, carried into a shipped card


def refresh_card(directory: Path, store: ModelStore, version: str) -> dict[str, Any]:
    """The shipped card of ``directory`` with the calibration and validation figures ``store`` holds for
    its version (fitted after it was exported); the weights and the rest of the card are left as they are."""
    record = json.loads((directory / CARD).read_text())
    if str(record["version"]) != version:
        raise ValueError(f"{directory} ships {record['version']}, not {version}")
    card = store.meta(version).card or {}
    record["card"].update({k: card[k] for k in CARRIED if card.get(k) is not None})
    (directory / CARD).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return record["card"]


def install_all(store: ModelStore, directory: Path) -> dict[str, str]:
    """Every shipped model added to ``store``, promoted for its route -> {route: version}."""
    served = {}
    for route, path in shipped_models(directory).items():
        version = install(store, path)
        store.promote(version, room_type=None if route == "default" else route, by="install", why="shipped model")
        served[route] = version
    return served


def halved(bundle: ModelBundle) -> ModelBundle:
    """The bundle with its weights rounded through float16 (what a shipped model serves)."""
    br, sr = networks_from(bundle.config, _half(bundle.state_dict()))
    return ModelBundle(bundle.config, br, sr, bundle.version, bundle.trained, dict(bundle.extra))


def half_precision_error(bundle: ModelBundle, seed: int = 0, objects: int = 12) -> float:
    """Largest change of R^b over a seeded random scene when the weights go through float16."""
    half_bundle = halved(bundle)
    rng = np.random.default_rng(seed)
    xyz = torch.from_numpy(rng.uniform(-0.5, 0.5, (objects, bundle.config.n_points, 3)).astype(np.float32))
    with torch.no_grad():
        full = torch.sigmoid(bundle.br(xyz))
        half = torch.sigmoid(half_bundle.br(xyz))
    return float((full - half).abs().max())


def main() -> None:
    parser = argparse.ArgumentParser(description="Export a model-store version as the shipped model.")
    parser.add_argument("version")
    parser.add_argument("--store", type=Path, default=Path("var/models"))
    parser.add_argument("--out", type=Path, default=SHIPPED_DIR / "default", help="default: the generalist's place")
    parser.add_argument("--data-version", default=None, help="e.g. v1-seed0 (benchmark version and seed)")
    parser.add_argument("--training-command", default=None, help="how the version was trained")
    parser.add_argument("--notes", default=None)
    parser.add_argument(
        "--refresh-card",
        action="store_true",
        help="only carry the store's calibration and validation into --out's card",
    )
    args = parser.parse_args()
    store = ModelStore(args.store)
    if args.refresh_card:
        print(json.dumps(refresh_card(args.out, store, args.version), indent=1, sort_keys=True))
        return
    card = {
        "data_version": args.data_version,
        "training_command": args.training_command,
        "notes": args.notes,
        "code_version": code_version(),
    }
    written = export(store, args.version, args.out, card)
    size = (args.out / WEIGHTS).stat().st_size
    error = half_precision_error(store.load(args.version))
    print(f"shipped {args.version} to {args.out}: {size / 1e6:.2f} MB of float16 weights")
    print(f"max |R^b(float32) - R^b(float16 weights)| on a random scene: {error:.2e}")
    print(json.dumps(written, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
