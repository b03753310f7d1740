"""What a trained model's beliefs and features look like on test scenes: are they ever sure, and do
its features know categories?

    .venv/bin/python bench/probe_model.py BUNDLE_DIR [--data-dir var/data] [--scenes 5]

BUNDLE_DIR is a store version's `bundle/` (var/models/versions/V/bundle) or the shipped directory.
Per room type, on `--scenes` test scenes: the largest R^b and SR-Prior R^s, the median on true pairs
and on the others, and the entries above tau; then a linear probe (logistic regression) of the
encoder's features naming each object's category, fitted on 25 training scenes per room type of
bathrooms and kitchens and scored on 10 test scenes of each (the majority class next to it). The
benchmark's categories are read here only, never by the model. Last, model-free: the share of true
pairs in category pairs that relate every time (training splits). Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_train import scene_probabilities  # noqa: E402
from services.env.benchmark.store import BenchmarkStore  # noqa: E402
from services.model.bundle import ModelBundle, load_bundle  # noqa: E402
from services.model.shipped import load as load_shipped  # noqa: E402

ROOMS = ("bathroom", "kitchen", "bedroom", "living_room")


def beliefs(bundle: ModelBundle, store: BenchmarkStore, scenes: int) -> None:
    tau = bundle.config.tau
    print(
        f"{'room':<12}{'max R^b':>9}{'max R^s':>9}{'R^s true':>10}{'R^s other':>11}{f'> {tau}':>7}{'of them true':>14}"
    )
    for room in ROOMS:
        rb_max, rs_max, true, other, above, hits = [], [], [], [], 0, 0
        for summary in store.list_scenes(room_type=room, split="test")[:scenes]:
            scene = store.load(summary.scene_id)
            truth = np.asarray(scene.adjacency()) > 0.5
            with torch.no_grad():
                rb, rs = (x.numpy() for x in scene_probabilities(bundle, scene))
            rb_max.append(rb.max())
            rs_max.append(rs.max())
            true += list(rs[truth])
            other += list(rs[~truth])
            above += int((rs > tau).sum())
            hits += int(((rs > tau) & truth).sum())
        print(
            f"{room:<12}{max(rb_max):>9.3f}{max(rs_max):>9.3f}{np.median(true):>10.3f}{np.median(other):>11.4f}"
            f"{above:>7}{hits:>14}"
        )


def category_probe(bundle: ModelBundle, store: BenchmarkStore) -> None:
    from sklearn.linear_model import LogisticRegression

    def features(split: str, count: int) -> tuple[np.ndarray, np.ndarray]:
        xs, ys = [], []
        for room in ("bathroom", "kitchen"):
            for summary in store.list_scenes(room_type=room, split=split)[:count]:
                scene = store.load(summary.scene_id)
                with torch.no_grad():
                    xs.append(bundle.br.encode(torch.from_numpy(scene.points).float()).numpy())
                ys += [o.category for o in scene.objects]
        return np.concatenate(xs), np.asarray(ys)

    x_train, y_train = features("train", 25)
    x_test, y_test = features("test", 10)
    probe = LogisticRegression(max_iter=2000).fit(x_train, y_train)
    majority = max(float(np.mean(y_test == c)) for c in set(y_test))
    print(
        f"linear category probe on the encoder's features: train {probe.score(x_train, y_train):.3f}, "
        f"test {probe.score(x_test, y_test):.3f} ({len(set(y_train))} categories; majority class {majority:.3f})"
    )


def always_related_share(store: BenchmarkStore) -> None:
    """Share of true pairs, per room type over its training split, whose (trigger category, responder
    category, same object) holds a relation every time it occurs: what category recognition alone
    could be sure of. Model-free."""
    from collections import Counter

    for room in ROOMS:
        seen: Counter[tuple[str, str, bool]] = Counter()
        related: Counter[tuple[str, str, bool]] = Counter()
        for summary in store.list_scenes(room_type=room, split="train"):
            scene = store.load(summary.scene_id)
            truth = np.asarray(scene.adjacency()) > 0.5
            cats = [o.category for o in scene.objects]
            for i, a in enumerate(cats):
                for j, b in enumerate(cats):
                    seen[a, b, i == j] += 1
                    related[a, b, i == j] += int(truth[i, j])
        always = sum(n for k, n in related.items() if n == seen[k])
        print(f"{room:<12} true pairs in always-related category pairs: {always / sum(related.values()):.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("--data-dir", type=Path, default=Path(os.environ.get("IFR_DATA_DIR", "var/data")))
    ap.add_argument("--scenes", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    bundle = load_shipped(args.bundle)[0] if (args.bundle / "card.json").exists() else load_bundle(args.bundle)
    bundle.br.eval()
    bundle.sr.eval()
    store = BenchmarkStore(args.data_dir)
    print(f"model {args.bundle}, {args.scenes} test scenes per room type, load {os.getloadavg()[0]:.2f}")
    beliefs(bundle, store, args.scenes)
    category_probe(bundle, store)
    always_related_share(store)


if __name__ == "__main__":
    main()
