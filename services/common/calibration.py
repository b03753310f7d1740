"""Calibrating beliefs: a map from a network's probability to how often such an entry is a relation.

Fitted per model version, separately for the prior R^s and the posterior, on entries of the training
split's validation scenes (never the test split), and applied by the model service to every answer, so
that the stop rule and tau read calibrated numbers. Three maps, chosen by measurement (held-out log loss):
- ``temperature``: sigmoid(logit(p) / T);
- ``platt``: sigmoid(a * logit(p) + b);
- ``beta``: sigmoid(a * ln(p) - b * ln(1 - p) + c), a, b >= 0 (Kull et al., 2017: beta calibration), which
  can bend the two tails separately; Platt is its special case a = b. Beliefs of a sparse graph are
  skewed (nearly every entry near 0), where one slope for both tails does not fit.

The figure that matters is ECE over the entries the decisions read: almost every entry of an N x N
belief sits near 0, so ECE over all entries is near 0 by construction. ``ece(..., floor=0.1)`` bins
only entries with belief >= 0.1 (10 equal-width bins over [0, 1]), weighted by their count. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Method = Literal["identity", "temperature", "platt", "beta"]
METHODS: tuple[Method, ...] = ("temperature", "platt", "beta")
ECE_FLOOR = 0.1
_EPS = 1e-6


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, _EPS, 1 - _EPS)
    return np.log(p) - np.log1p(-p)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


@dataclass(frozen=True)
class Calibration:
    method: Method = "identity"
    params: list[float] = field(default_factory=list)

    def apply(self, p: np.ndarray) -> np.ndarray:
        """Calibrated probabilities of ``p`` (any shape), float32; exact 0 and 1 (observed rows) stay."""
        p = np.asarray(p, dtype=np.float64)
        if self.method == "identity":
            out = p
        elif self.method == "temperature":
            out = _sigmoid(_logit(p) / self.params[0])
        elif self.method == "beta":
            q = np.clip(p, _EPS, 1 - _EPS)
            a, b, c = self.params
            out = _sigmoid(a * np.log(q) - b * np.log1p(-q) + c)
        else:
            out = _sigmoid(self.params[0] * _logit(p) + self.params[1])
        out = np.where((p == 0.0) | (p == 1.0), p, out)
        return out.astype(np.float32)

    def to_dict(self) -> dict[str, object]:
        return {"method": self.method, "params": [float(v) for v in self.params]}

    @classmethod
    def from_dict(cls, raw: dict[str, object] | None) -> Calibration:
        if not raw:
            return cls()
        method = str(raw.get("method", "identity"))
        if method not in ("identity", *METHODS):
            raise ValueError(f"unknown calibration method {method!r}")
        params = raw.get("params", [])
        assert isinstance(params, list)
        return cls(method, [float(v) for v in params])  # type: ignore[arg-type]


def ece(p: np.ndarray, y: np.ndarray, *, floor: float = 0.0, bins: int = 10) -> float:
    """Expected calibration error over entries with p >= ``floor``: 10 equal-width bins over [0, 1],
    |mean(p) - mean(y)| per bin weighted by its share of those entries (0 when there are none)."""
    p, y = np.asarray(p, dtype=np.float64).ravel(), np.asarray(y, dtype=np.float64).ravel()
    keep = p >= floor
    p, y = p[keep], y[keep]
    if p.size == 0:
        return 0.0
    index = np.minimum((p * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        in_bin = index == b
        if in_bin.any():
            total += in_bin.sum() * abs(p[in_bin].mean() - y[in_bin].mean())
    return float(total / p.size)


def _nll(q: np.ndarray, y: np.ndarray) -> float:
    q = np.clip(q, _EPS, 1 - _EPS)
    return float(-(y * np.log(q) + (1 - y) * np.log1p(-q)).mean())


def fit(p: np.ndarray, y: np.ndarray, method: Method) -> Calibration:
    """The map of ``method`` fitted to probabilities ``p`` and labels ``y`` (0/1), by log loss for the
    parametric ones (a grid, then a local refinement: two parameters need no optimiser library)."""
    p, y = np.asarray(p, dtype=np.float64).ravel(), np.asarray(y, dtype=np.float64).ravel()
    if method == "identity":
        return Calibration()
    if method == "beta":
        return _fit_beta(p, y)
    z = _logit(p)
    if method == "temperature":
        grid = np.exp(np.linspace(np.log(0.2), np.log(5.0), 121))
        best = min(grid, key=lambda t: _nll(_sigmoid(z / t), y))
        fine = np.linspace(best * 0.95, best * 1.05, 41)
        return Calibration("temperature", [float(min(fine, key=lambda t: _nll(_sigmoid(z / t), y)))])
    a_grid, b_grid = np.linspace(0.1, 3.0, 59), np.linspace(-4.0, 4.0, 81)
    a, b = min(((a, b) for a in a_grid for b in b_grid), key=lambda ab: _nll(_sigmoid(ab[0] * z + ab[1]), y))
    a_fine, b_fine = np.linspace(a - 0.05, a + 0.05, 11), np.linspace(b - 0.1, b + 0.1, 21)
    a, b = min(((a, b) for a in a_fine for b in b_fine), key=lambda ab: _nll(_sigmoid(ab[0] * z + ab[1]), y))
    return Calibration("platt", [float(a), float(b)])


def _logistic(x: np.ndarray, y: np.ndarray, iterations: int = 50, ridge: float = 1e-6) -> np.ndarray:
    """Weights w minimising the log loss of sigmoid(x @ w): Newton's method (the problem is convex)."""
    w = np.zeros(x.shape[1])
    for _ in range(iterations):
        q = _sigmoid(x @ w)
        gradient = x.T @ (q - y)
        hessian = (x * (q * (1 - q))[:, None]).T @ x + ridge * np.eye(x.shape[1])
        step = np.linalg.solve(hessian, gradient)
        w -= step
        if np.abs(step).max() < 1e-9:
            break
    return w


def _fit_beta(p: np.ndarray, y: np.ndarray) -> Calibration:
    """Beta calibration by logistic regression on [ln p, -ln(1 - p), 1]; a negative slope (which would
    make the map non-monotone) is dropped and the rest refitted, as Kull et al. do."""
    q = np.clip(p, _EPS, 1 - _EPS)
    features = {"a": np.log(q), "b": -np.log1p(-q)}
    kept = ["a", "b"]
    while True:
        x = np.stack([*(features[k] for k in kept), np.ones_like(q)], axis=1)
        w = _logistic(x, y)
        negative = [k for k, v in zip(kept, w[:-1], strict=True) if v < 0]
        if not negative:
            break
        kept.remove(negative[0])
    weights = dict(zip(kept, w[:-1], strict=True))
    return Calibration("beta", [float(weights.get("a", 0.0)), float(weights.get("b", 0.0)), float(w[-1])])


@dataclass(frozen=True)
class Choice:
    calibration: Calibration
    held_out: dict[str, dict[str, float]]  # method -> {"nll", "ece", "ece_floor"} on the held-out half


def choose(p: np.ndarray, y: np.ndarray, groups: np.ndarray, *, floor: float = ECE_FLOOR) -> Choice:
    """Each method fitted on half the scenes (``groups``: each entry's scene) and measured on the other
    half; the one with the lowest held-out log loss (a proper score: a map cannot win it by pushing
    beliefs below the ECE floor, as it could win ECE over entries >= floor) is refitted on all."""
    p, y, groups = np.asarray(p).ravel(), np.asarray(y).ravel(), np.asarray(groups).ravel()
    scenes = np.unique(groups)
    fit_half = np.isin(groups, scenes[::2])
    held: dict[str, dict[str, float]] = {}
    for method in ("identity", *METHODS):
        mapped = fit(p[fit_half], y[fit_half], method).apply(p[~fit_half])  # type: ignore[arg-type]
        truth = y[~fit_half]
        held[method] = {
            "nll": _nll(mapped, truth),
            "ece": ece(mapped, truth),
            "ece_floor": ece(mapped, truth, floor=floor),
        }
    best = min(held, key=lambda m: held[m]["nll"])
    return Choice(fit(p, y, best), held)  # type: ignore[arg-type]
