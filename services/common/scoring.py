"""How a predicted relation graph is scored against the truth (docs/reference.md, Metrics): per scene over all N x N
entries, observed rows included; the evaluation tables average these per-scene figures.
One definition for the demo, the orchestrator's tables and remote evaluation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Scores:
    precision: float
    recall: float
    f1: float
    mcc: float
    true_positives: int
    predicted: int
    actual: int


def score_graph(predicted: np.ndarray, truth: np.ndarray) -> Scores:
    """predicted, truth: bool [N, N]. A prediction equal to the truth scores 1 on every metric (an
    empty prediction on a scene without relations included, and a full one on a full truth, whose
    MCC is otherwise 0/0); any other ratio with a zero denominator counts as 0."""
    if predicted.shape != truth.shape or predicted.ndim != 2:
        raise ValueError(f"graphs must be the same [N, N] shape, got {predicted.shape} and {truth.shape}")
    p, t = predicted.astype(bool), truth.astype(bool)
    tp = int((p & t).sum())
    fp = int((p & ~t).sum())
    fn = int((~p & t).sum())
    tn = int(p.size - tp - fp - fn)
    if fp == fn == 0:
        return Scores(1.0, 1.0, 1.0, 1.0, tp, tp, tp)
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    denom = math.sqrt(float(tp + fp) * (tp + fn) * (tn + fp) * (tn + fn))
    mcc = (tp * tn - fp * fn) / denom if denom else 0.0
    return Scores(precision, recall, f1, mcc, tp, tp + fp, tp + fn)
