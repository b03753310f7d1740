"""The figures of the evaluation tables: per-scene scores averaged over scenes with a bootstrap interval,
the relation-kind and seen/unseen breakdowns, and calibration (reliability bins, ECE, temperature).

Per-scene P/R/F1/MCC come from ``services.common.scoring`` (one definition system-wide); everything here
aggregates them. Bin counts are additive, so scene results saved one by one combine exactly later.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

CALIBRATION_BINS = 10


@dataclass(frozen=True)
class Interval:
    mean: float
    low: float
    high: float

    def to_list(self) -> list[float]:
        return [self.low, self.high]


def bootstrap_mean(values: Sequence[float], *, resamples: int = 2000, level: float = 0.95, seed: int = 0) -> Interval:
    """Mean of per-scene values and its percentile bootstrap interval (scenes resampled with
    replacement). One value gives a zero-width interval; none gives NaNs."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return Interval(float("nan"), float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(means, [alpha, 1.0 - alpha])
    return Interval(float(x.mean()), float(low), float(high))


def counts_f1(tp: int, predicted: int, actual: int) -> tuple[float, float, float]:
    """(precision, recall, F1) from counts; a zero denominator counts as 0 (as scoring.py)."""
    precision = tp / predicted if predicted else 0.0
    recall = tp / actual if actual else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1


def kind_masks(truth_kinds: dict[tuple[int, int], str], n: int) -> dict[str, np.ndarray]:
    """Masks over the N x N entries for the breakdown by relation kind.

    ``self`` and ``binary`` split every entry (diagonal / off-diagonal), so predictions there have a
    kind and precision is defined. ``one_to_one`` / ``many_to_many`` are kinds of true relations only
    (a false positive has no relation type), so only recall is defined: their masks hold true entries.
    """
    diagonal = np.eye(n, dtype=bool)
    masks = {"self": diagonal, "binary": ~diagonal}
    for kind in ("one_to_one", "many_to_many"):
        m = np.zeros((n, n), dtype=bool)
        for (i, j), k in truth_kinds.items():
            if k == kind:
                m[i, j] = True
        masks[kind] = m
    return masks


def masked_counts(predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> dict[str, int]:
    """tp / predicted / actual restricted to the entries of ``mask``."""
    p, t = predicted & mask, truth & mask
    return {"tp": int((p & t).sum()), "predicted": int(p.sum()), "actual": int(t.sum())}


def reliability_counts(belief: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> dict[str, list]:
    """Per-bin sums over the entries of ``mask`` (all if None): how many, their summed belief and their
    summed truth. Bins are [k/B, (k+1)/B), the last one closed."""
    p = np.asarray(belief, dtype=np.float64)
    t = np.asarray(truth, dtype=bool)
    if mask is not None:
        p, t = p[mask], t[mask]
    p, t = p.ravel(), t.ravel()
    idx = np.minimum((p * CALIBRATION_BINS).astype(int), CALIBRATION_BINS - 1)
    count = np.bincount(idx, minlength=CALIBRATION_BINS)
    conf = np.bincount(idx, weights=p, minlength=CALIBRATION_BINS)
    hits = np.bincount(idx, weights=t.astype(np.float64), minlength=CALIBRATION_BINS)
    return {"count": count.tolist(), "confidence": conf.tolist(), "positives": hits.tolist()}


def add_reliability(a: dict[str, list] | None, b: dict[str, list]) -> dict[str, list]:
    if a is None:
        return {k: list(v) for k, v in b.items()}
    return {k: [x + y for x, y in zip(a[k], b[k], strict=True)] for k in a}


def expected_calibration_error(bins: dict[str, list], floor: float = 0.0) -> float:
    """ECE = sum_b (n_b / n) |mean belief_b - frequency_b| over the bins at or above ``floor`` (a bin
    edge, e.g. ``services.common.calibration.ECE_FLOOR``): how far a stated probability is from how
    often it comes true (NaN without entries). Over all entries of a sparse graph the bin [0, 0.1)
    holds nearly all of them and the figure says little; over beliefs >= 0.1 it says how far a
    belief that could decide an edge is from the truth."""
    first = int(round(floor * CALIBRATION_BINS))
    if abs(first - floor * CALIBRATION_BINS) > 1e-9:
        raise ValueError(f"floor {floor} is not a bin edge of {CALIBRATION_BINS} bins")
    count = np.asarray(bins["count"], dtype=np.float64)[first:]
    total = count.sum()
    if total == 0:
        return float("nan")
    nonzero = count > 0
    confidence, positives = np.asarray(bins["confidence"])[first:], np.asarray(bins["positives"])[first:]
    gap = np.abs(confidence[nonzero] - positives[nonzero])
    return float(gap.sum() / total)


def apply_temperature(belief: np.ndarray, temperature: float) -> np.ndarray:
    """sigmoid(logit(r) / T); exact 0/1 entries (observed rows) stay exact."""
    r = np.asarray(belief, dtype=np.float64)
    clipped = np.clip(r, 1e-7, 1 - 1e-7)
    scaled = 1.0 / (1.0 + np.exp(-np.log(clipped / (1 - clipped)) / temperature))
    return np.where((r == 0.0) | (r == 1.0), r, scaled).astype(np.float32)


def fit_temperature(beliefs: Sequence[np.ndarray], truths: Sequence[np.ndarray]) -> float:
    """The temperature minimising the mean binary cross-entropy of the beliefs' entries (a grid over
    0.05..20 in log space, then a finer grid around the best: robust, no optimiser to diverge)."""
    p = np.concatenate([np.asarray(b, dtype=np.float64).ravel() for b in beliefs])
    y = np.concatenate([np.asarray(t, dtype=bool).ravel() for t in truths])
    logit = np.log(np.clip(p, 1e-7, 1 - 1e-7) / np.clip(1 - p, 1e-7, 1))

    def nll(temperature: float) -> float:
        q = np.clip(1.0 / (1.0 + np.exp(-logit / temperature)), 1e-7, 1 - 1e-7)
        return float(-(y * np.log(q) + (~y) * np.log(1 - q)).mean())

    grid = np.exp(np.linspace(np.log(0.05), np.log(20.0), 61))
    best = float(grid[int(np.argmin([nll(t) for t in grid]))])
    fine = best * np.exp(np.linspace(-0.12, 0.12, 25))
    return float(fine[int(np.argmin([nll(t) for t in fine]))])
