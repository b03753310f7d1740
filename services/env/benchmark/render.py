"""Pictures of the benchmark: a scene seen from above with ids and relation arrows, and a gallery
of a category's geometry variants as point clouds. Matplotlib with the Agg backend (no display).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import FancyArrowPatch, Patch, Rectangle  # noqa: E402

from services.env.benchmark.categories import IN_DISTRIBUTION_VARIANTS, by_name  # noqa: E402
from services.env.benchmark.scene import Scene  # noqa: E402

MOUNT_COLOURS = {
    "floor": "#8d99ae",
    "cover": "#e9ecef",
    "surface": "#f4a261",
    "wall": "#2a9d8f",
    "ceiling": "#b5838d",
    "part": "#e76f51",
    "held": "#ffd166",
    "shell": "#ffffff",
}


MOUNT_NAMES = {
    "floor": "furniture / floor",
    "cover": "rug, mat",
    "surface": "on a surface",
    "held": "in / on a holder",
    "wall": "on a wall",
    "ceiling": "on the ceiling",
    "part": "part (sink, burner, knob)",
}


def render_scene(scene: Scene, out: str | Path, dpi: int = 110) -> Path:
    """Top-down view: boxes by mount, interactive objects named ("12 LightSwitch"), others by id,
    one arrow per relation (loops for self), and a legend beside the room."""
    width, depth, _ = scene.room_size
    side = 10.0
    fig, ax = plt.subplots(figsize=(side + 4.0, side * depth / max(width, 1e-6) + 1.0))
    ax.add_patch(Rectangle((0, 0), width, depth, fill=False, lw=3, ec="black"))
    interactive = set(scene.interactive_ids())
    _draw_objects(ax, scene, interactive)
    _draw_relations(ax, scene)
    ax.set_xlim(-0.2, width + 0.2)
    ax.set_ylim(-0.2, depth + 0.2)
    ax.set_aspect("equal")
    ax.set_title(
        f"{scene.scene_id}: {scene.num_objects} objects, {len(interactive)} interactive, "
        f"{len(scene.relations)} relations (ground truth)",
        fontsize=12,
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    _legend(ax, scene)
    return _save(fig, out, dpi)


def _legend(ax: plt.Axes, scene: Scene) -> None:
    mounts = sorted({o.mount for o in scene.objects} - {"shell"}, key=list(MOUNT_NAMES).index)
    handles: list[Artist] = [Patch(fc=MOUNT_COLOURS[m], ec="grey", alpha=0.6, label=MOUNT_NAMES[m]) for m in mounts]
    handles += [
        Patch(fc="white", ec="black", lw=1.5, label="interactive (named)"),
        Line2D([], [], color="crimson", marker=">", lw=1.2, label="relation: trigger -> responder"),
        Line2D([], [], color="crimson", marker="o", mfc="none", lw=0, label="self relation"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=10, frameon=False)


def _draw_objects(ax: plt.Axes, scene: Scene, interactive: set[int]) -> None:
    order = np.argsort(scene.centres[:, 2])  # low things first, so that what is on top stays visible
    for i in order:
        obj = scene.objects[i]
        if obj.mount == "shell":
            continue
        c, e = scene.centres[i], scene.extents[i]
        strong = i in interactive
        ax.add_patch(
            Rectangle(
                (c[0] - e[0] / 2, c[1] - e[1] / 2),
                e[0],
                e[1],
                alpha=0.55,
                fc=MOUNT_COLOURS.get(obj.mount, "grey"),
                ec="black" if strong else "grey",
                lw=1.5 if strong else 0.4,
            )
        )
        ax.text(
            c[0],
            c[1],
            f"{obj.id} {obj.category}" if strong else str(obj.id),
            fontsize=8 if strong else 6,
            ha="center",
            va="center",
            color="black" if strong else "dimgrey",
            zorder=5 if strong else 3,
            bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 0.5} if strong else None,
        )


def _draw_relations(ax: plt.Axes, scene: Scene) -> None:
    for rel in scene.relations:
        a = (float(scene.centres[rel.trigger, 0]), float(scene.centres[rel.trigger, 1]))
        b = (float(scene.centres[rel.responder, 0]), float(scene.centres[rel.responder, 1]))
        if rel.trigger == rel.responder:
            ax.add_patch(plt.Circle((a[0] + 0.06, a[1] + 0.06), 0.06, fill=False, ec="crimson", lw=0.8))
            continue
        ax.add_patch(
            FancyArrowPatch(
                a,
                b,
                arrowstyle="-|>",
                mutation_scale=8,
                color="crimson",
                lw=1.0,
                alpha=0.8,
                connectionstyle="arc3,rad=0.15",
            )
        )


def render_gallery(category: str, points: list[np.ndarray], out: str | Path, dpi: int = 120) -> Path:
    """One 3-D scatter per variant (variants 12-15 are held out for the OOD split)."""
    if category not in by_name():
        raise KeyError(category)
    cols = 4
    rows = int(np.ceil(len(points) / cols))
    fig = plt.figure(figsize=(3 * cols, 3 * rows))
    for k, pts in enumerate(points):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.6, c=pts[:, 2], cmap="viridis")
        ax.set_xlim(-0.5, 0.5)
        ax.set_ylim(-0.5, 0.5)
        ax.set_zlim(-0.5, 0.5)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        held_out = " (OOD)" if k >= IN_DISTRIBUTION_VARIANTS else ""
        ax.set_title(f"{category}/{k:02d}{held_out}", fontsize=8)
    fig.suptitle(f"{category}: family '{by_name()[category].family}'", fontsize=11)
    return _save(fig, out, dpi)


def _save(fig: plt.Figure, out: str | Path, dpi: int) -> Path:
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
