"""One dataclass with every hyperparameter of the model service's networks and losses.

The defaults are the paper's configuration (docs/reference.md, Networks; Replay and loops);
`NetConfig.cpu()` is the preset this project trains and serves by default (same structure and input,
sized for 2 CPU cores; see its docstring for the measurement); `NetConfig.tiny()` is a reduced one
for fast tests. The config travels with the weights (config.json of a bundle); `preset(name)` names all three.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

EDGE_INITS = ("br_prior", "all_ones", "distance_only", "prior_only")
HEAD_ACTIVATIONS = ("relu", "leaky_relu")
PRESETS = ("cpu", "paper", "tiny")
SIZE_FIELDS = frozenset(
    {
        "sa_npoints",
        "sa_radii",
        "sa_nsample",
        "sa_mlps",
        "feat_dim",
        "pair_hidden",
        "context_hidden",
        "sr_self",
        "sr_gcn",
        "sr_decoder",
    }
)
"""The fields that size the networks (what a preset fixes); the rest tune a given network."""
DEFAULT_PRESET = "cpu"


@dataclass(frozen=True)
class NetConfig:
    # --- PointNet++ encoder (BR-Prior-Net, shared by SR-Net) ---
    n_points: int = 2048
    """points per object cloud (zero-centred, unit-sized)."""
    sa_npoints: tuple[int, ...] = (512, 128, 32, 1)
    """centres kept by each set-abstraction level."""
    sa_radii: tuple[float, ...] = (0.2, 0.4, 0.8, 3.2)
    """ball radius of each level, in units of the unit-sized shape."""
    sa_nsample: int = 64
    """neighbours grouped per centre, every level."""
    sa_mlps: tuple[tuple[int, ...], ...] = ((64, 64, 128), (128, 128, 256), (256, 256, 512), (512, 512, 512))
    """widths of each level's shared MLP; level 1 sees relative xyz plus xyz as its input feature."""
    feat_dim: int = 64
    """object feature after the final Linear 512->64 + BN + ReLU."""

    # --- BR pair head on [f_i, f_j, 1(i == j)] ---
    pair_hidden: tuple[int, ...] = (64, 16, 4)
    """hidden widths (BN + ReLU after each), then a linear layer to one logit."""

    head_activation: str = "relu"
    """activation between the layers of both pair heads (BR's and SR's decoder): "relu" (the
    paper's) or "leaky_relu" (slope 0.1). With ReLU a head can settle where every unit feeding
    the output is off for the likeliest pairs, so they sit at sigmoid(output bias) and get no
    gradient to leave it (the first shipped model: R^b capped at 0.309). A leaky unit still passes
    gradient when off. Bundles saved before this field existed load as "relu", as they were trained."""

    # --- SR-Net (SR-Prior-Net = SR-Posterior-Net) ---
    context_hidden: int = 32
    """width of the embedding MLP of [scene-centred position, scale] added to the node feature."""
    sr_self: tuple[int, ...] = (32, 32, 16)
    """self-branch MLP widths (feat -> 32 -> 32 -> 16)."""
    sr_gcn: tuple[int, ...] = (32, 32, 16)
    """GCN branch widths, one GCN layer each (3 layers)."""
    sr_decoder: tuple[int, ...] = (32, 32, 32)
    """pair decoder on [z_i, z_j, w_ij] (2*32+1 = 65) -> 32 -> 32 -> 32 -> 1."""
    edge_init: str = "br_prior"
    """GCN edge initialisation: one of EDGE_INITS (see nets/edges.py)."""
    gamma: float = 0.6
    """scaling of prior and distance edges (paper ablates 0.4 / 0.6 / 0.8 / 1.0)."""
    near_distance: float = 0.5
    """metres; objects closer than this get a distance edge."""

    # --- decisions and losses ---
    tau: float = 0.9
    """final graph is R > tau; also the threshold of held-out precision / recall."""
    pos_weight: float = 5.0
    """BCE weight of positive entries (relations are sparse)."""

    def __post_init__(self) -> None:
        levels = len(self.sa_npoints)
        if not (len(self.sa_radii) == len(self.sa_mlps) == levels):
            raise ValueError("sa_npoints, sa_radii and sa_mlps need one entry per level")
        if self.edge_init not in EDGE_INITS:
            raise ValueError(f"edge_init must be one of {EDGE_INITS}, got {self.edge_init!r}")
        if self.head_activation not in HEAD_ACTIVATIONS:
            raise ValueError(f"head_activation must be one of {HEAD_ACTIVATIONS}, got {self.head_activation!r}")
        if self.sa_npoints[0] > self.n_points:
            raise ValueError("first level cannot keep more centres than the cloud has points")

    @property
    def z_dim(self) -> int:
        """SR node embedding width: self branch + GCN branch (16 + 16 = 32)."""
        return self.sr_self[-1] + self.sr_gcn[-1]

    @classmethod
    def cpu(cls, **overrides: Any) -> NetConfig:
        """The CPU preset: the paper's 2,048-point input, 4 SA levels and 64-d feature, with 128/32/8/1
        centres, 16 neighbours and half the widths.

        Chosen by measurement (training throughput, forward + backward on real bathroom objects, 2
        threads, float32 / bfloat16 autocast, objects/s): paper 2.8 / 7.8; 512 centres K=64 half
        width 7.4 / 16; 512 K=32 half 23 / 40; 256 K=32 half 60 / 90; 256 K=16 quarter 312 / 421;
        128 K=32 quarter 298 / 432; 128 K=16 half 296 / 459. The default schedule needs ~300
        objects/s to fit its 12 minutes; among the configurations that do, this one keeps the most
        width (its twice-as-wide sibling is `NetConfig.cpu_wide()`; bench/bench_train.py compares
        their held-out F1). Its heads are leaky (see `head_activation`).
        """
        base: dict[str, Any] = dict(
            head_activation="leaky_relu",
            sa_npoints=(128, 32, 8, 1),
            sa_nsample=16,
            sa_mlps=((32, 32, 64), (64, 64, 128), (128, 128, 256), (256, 256, 256)),
        )
        base.update(overrides)
        return cls(**base)

    @classmethod
    def cpu_wide(cls, **overrides: Any) -> NetConfig:
        """The CPU preset at twice its widths (the paper's widths): the accuracy check of `cpu()`."""
        return cls.cpu(**{"sa_mlps": NetConfig().sa_mlps, **overrides})

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> NetConfig:
        """``cpu`` | ``paper`` | ``tiny`` with fields overridden; ValueError for an unknown name or
        field (a typo must not pass silently)."""
        if name not in PRESETS:
            raise ValueError(f"preset must be one of {PRESETS}, got {name!r}")
        names = {f.name for f in fields(cls)}
        unknown = set(overrides) - names
        if unknown:
            raise ValueError(f"unknown NetConfig fields: {sorted(unknown)}")
        base = cls.cpu() if name == "cpu" else cls.tiny() if name == "tiny" else cls()
        return cls.from_dict({**base.to_dict(), **overrides})

    @classmethod
    def tiny(cls, **overrides: Any) -> NetConfig:
        """A small configuration for tests: 128 points, narrow widths, same structure."""
        base: dict[str, Any] = dict(
            n_points=128,
            sa_npoints=(32, 8, 4, 1),
            sa_nsample=8,
            sa_mlps=((8, 8, 16), (16, 16, 16), (16, 16, 32), (32, 32, 32)),
            feat_dim=16,
            pair_hidden=(16, 8, 4),
            context_hidden=8,
            sr_self=(8, 8, 8),
            sr_gcn=(8, 8, 8),
            sr_decoder=(8, 8, 8),
        )
        base.update(overrides)
        return cls(**base)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NetConfig:
        """Inverse of to_dict; unknown keys are an error so a typo cannot pass silently."""
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown NetConfig fields: {sorted(unknown)}")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key == "sa_mlps":
                value = tuple(tuple(int(w) for w in level) for level in value)
            elif isinstance(value, list):
                value = tuple(value)
            kwargs[key] = value
        return cls(**kwargs)
