"""The figures of ``results/`` (matplotlib, Agg): F1 against the number of interactions per room type and
method, the categories the adaptation touches most, reliability diagrams per room type (prior and
posterior), and one qualitative top-down scene per room type (truth, prior, posterior, interactions).
Only saved cells are read; nothing is recomputed here."""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from services.reproduce.cells import CellRecord  # noqa: E402
from services.reproduce.methods import METHODS, OURS  # noqa: E402

TOP_CATEGORIES = 12
# one line per distinct belief (the test-time-only methods share Ours-Final's prior)
RELIABILITY_METHODS = (
    "Ours-Final",
    "Ours-Final+T",
    "Abla-NoScenePrior",
    "Abla-NoBinaryPrior",
    "Abla-RandomExplore",
    "Interaction-Exploration",
)


def _rooms(records: list[CellRecord]) -> list[str]:
    return sorted({r.test_set for r in records if r.table == "main"})


def _curve(cells: list[CellRecord]) -> tuple[np.ndarray, np.ndarray]:
    """Mean F1 after t interactions over scenes; a scene that stopped keeps its final score."""
    scenes = [s for c in cells for s in c.scenes]
    horizon = max(len(s.steps) for s in scenes)
    f1 = np.array([[s.steps[min(t, len(s.steps) - 1)].f1 for t in range(horizon)] for s in scenes])
    return np.arange(horizon), f1.mean(axis=0)


def f1_against_interactions(records: list[CellRecord], path: Path) -> Path:
    """Per method the longest-budget cells (stop mode if it has one, else 20%), seed 0."""
    rooms = _rooms(records)
    fig, axes = plt.subplots(1, max(1, len(rooms)), figsize=(5 * max(1, len(rooms)), 4), squeeze=False)
    for ax, room in zip(axes[0], rooms, strict=False):
        for method in METHODS:
            cells = [
                r
                for r in records
                if r.table == "main" and r.test_set == room and r.method == method.name and r.seed == 0
            ]
            chosen = [c for c in cells if c.budget == "stop"] or [c for c in cells if c.budget == "0.2"]
            if not chosen or not chosen[0].scenes:
                continue
            x, y = _curve(chosen)
            ax.plot(x, y, label=method.name, lw=2.5 if method.name == OURS.name else 1.2)
        ax.set_title(room)
        ax.set_xlabel("interactions")
        ax.set_ylabel("F1 (mean over test scenes)")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def touched_categories(records: list[CellRecord], path: Path) -> Path:
    """Categories Ours-Final touches most at the 20% budget, as a share of its interactions."""
    rooms = _rooms(records)
    fig, axes = plt.subplots(1, max(1, len(rooms)), figsize=(5 * max(1, len(rooms)), 4.5), squeeze=False)
    for ax, room in zip(axes[0], rooms, strict=False):
        counts: Counter[str] = Counter()
        for r in records:
            if r.table == "main" and r.test_set == room and r.method == OURS.name and r.budget == "0.2":
                for s in r.scenes:
                    counts.update(s.touched_categories)
        total = sum(counts.values()) or 1
        top = counts.most_common(TOP_CATEGORIES)[::-1]
        ax.barh([c for c, _ in top], [n / total for _, n in top], color="#2a9d8f")
        ax.set_title(f"{room}: {total} interactions")
        ax.set_xlabel("share of Ours-Final's interactions (20% budget)")
        ax.tick_params(axis="y", labelsize=7)
    return _save(fig, path)


def reliability(rows: list[dict], room: str, path: Path) -> Path:
    """Reliability diagrams of one room type: prior and posterior, one line per method."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, which in zip(axes, ("prior", "posterior"), strict=True):
        ax.plot([0, 1], [0, 1], color="grey", ls="--", lw=1, label="perfectly calibrated")
        for row in (
            r for r in rows if r["room_type"] == room and r[f"bins_{which}"] and r["method"] in RELIABILITY_METHODS
        ):
            bins = row[f"bins_{which}"]
            count = np.asarray(bins["count"], dtype=float)
            keep = count > 0
            conf = np.asarray(bins["confidence"])[keep] / count[keep]
            freq = np.asarray(bins["positives"])[keep] / count[keep]
            ax.plot(conf, freq, marker="o", ms=3, label=f"{row['method']} (ECE>=0.1 {row[f'ece_{which}']:.3f})")
        ax.set_title(f"{room}: {which}")
        ax.set_xlabel("belief r_ij (bin mean)")
        ax.set_ylabel("frequency of a true relation")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.legend(fontsize=6)
    return _save(fig, path)


def qualitative(records: list[CellRecord], room: str, path: Path) -> Path | None:
    """The first Ours-Final 20% scene of the room type that kept its graphs: four top-down panels."""
    scene = next(
        (
            s
            for r in records
            if r.table == "main" and r.test_set == room and r.method == OURS.name and r.budget == "0.2"
            for s in r.scenes
            if s.edges and s.centres
        ),
        None,
    )
    if scene is None:
        return None
    xy = np.asarray(scene.centres)[:, :2]
    fig, axes = plt.subplots(1, 4, figsize=(20, 5.4))
    panels = (
        ("ground truth", scene.edges["truth"], "#264653"),
        ("prior (R^s > 0.9)", scene.edges["prior"], "#457b9d"),  # blue: orange read as the wrong edges' red
        ("posterior (R > 0.9)", scene.edges["final"], "#2a9d8f"),
    )
    truth = {tuple(e) for e in scene.edges["truth"]}
    for ax, (title, edges, colour) in zip(axes[:3], panels, strict=True):
        _objects(ax, xy)
        for i, j in edges:
            ok = (i, j) in truth
            _arrow(ax, xy[i], xy[j], colour if ok else "#d62828", alpha=0.9 if ok else 0.35)
        wrong = sum((i, j) not in truth for i, j in edges)
        ax.set_title(f"{title}: {len(edges)} edges, {wrong} wrong (red)")
    _objects(axes[3], xy)
    for k, i in enumerate(scene.touched, start=1):
        x, y = float(xy[i, 0]), float(xy[i, 1])
        axes[3].scatter([x], [y], s=160, facecolors="none", edgecolors="#e63946", lw=2)
        axes[3].annotate(f"{k}: {scene.categories[i]}", (x, y), fontsize=6, xytext=(4, 4), textcoords="offset points")
    axes[3].set_title(f"interactions ({len(scene.touched)} of {scene.num_objects} objects, in order)")
    fig.suptitle(f"{scene.scene_id}: F1 prior {scene.steps[0].f1:.3f} -> posterior {scene.final.f1:.3f}")
    return _save(fig, path)


def _objects(ax: plt.Axes, xy: np.ndarray) -> None:
    ax.scatter(xy[:, 0], xy[:, 1], s=10, color="#8d99ae", zorder=2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _arrow(ax: plt.Axes, a: np.ndarray, b: np.ndarray, colour: str, alpha: float) -> None:
    if np.allclose(a, b):
        ax.scatter([a[0]], [a[1]], s=60, facecolors="none", edgecolors=colour, alpha=alpha, zorder=3)  # self
        return
    ax.annotate(
        "",
        xy=(float(b[0]), float(b[1])),
        xytext=(float(a[0]), float(a[1])),
        arrowprops={"arrowstyle": "->", "color": colour, "alpha": alpha, "lw": 0.8},
    )


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_plots(out: Path, records: list[CellRecord], calibration_rows: list[dict]) -> list[Path]:
    written = [
        f1_against_interactions(records, out / "f1_vs_interactions.png"),
        touched_categories(records, out / "touched_categories.png"),
    ]
    by_room: defaultdict[str, list[dict]] = defaultdict(list)
    for row in calibration_rows:
        by_room[row["room_type"]].append(row)
    for room in _rooms(records):
        written.append(reliability(by_room[room], room, out / f"reliability_{room}.png"))
        picture = qualitative(records, room, out / f"qualitative_{room}.png")
        if picture is not None:
            written.append(picture)
    return written
