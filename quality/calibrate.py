"""Propose thresholds from labelled examples and measure precision/recall.

Positive means "rejected": precision is the share of rejected frames that are really
bad (a false reject costs a re-flight), recall the share of bad frames that are
rejected (a miss leaves a hole in the inspection). The search is coordinate ascent on
F1 over every threshold of the kind, starting from the current values; each candidate
lies midway between two observed scores, and ties go to the more lenient value.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from quality.thresholds import Thresholds

MAX_CANDIDATES = 256
MAX_PASSES = 8


@dataclass(frozen=True)
class Confusion:
    """Counts of a verdict against labels; positive = rejected."""

    true_reject: int
    false_reject: int
    true_accept: int
    false_accept: int

    @property
    def precision(self) -> float:
        rejected = self.true_reject + self.false_reject
        return self.true_reject / rejected if rejected else 1.0

    @property
    def recall(self) -> float:
        bad = self.true_reject + self.false_accept
        return self.true_reject / bad if bad else 1.0

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0


@dataclass(frozen=True)
class Calibration:
    thresholds: Thresholds
    before: Confusion
    after: Confusion


def _matrix(scores: Sequence[Mapping[str, float]], names: Sequence[str]) -> NDArray[np.float64]:
    return np.array([[s[n] for n in names] for s in scores], dtype=np.float64).reshape(
        len(scores), len(names))


def _violations(values: NDArray[np.float64], t: Thresholds) -> NDArray[np.bool_]:
    """One column per limit: True where the frame breaks it."""
    cols = []
    for i, limit in enumerate(t.LIMITS):
        bound = getattr(t, limit.key)
        cols.append(values[:, i] < bound if limit.bound == "min" else values[:, i] > bound)
    return np.stack(cols, axis=1) if cols else np.zeros((len(values), 0), bool)


def _rejected(values: NDArray[np.float64], t: Thresholds) -> NDArray[np.bool_]:
    return np.asarray(_violations(values, t).any(axis=1), dtype=bool)


def _confusion(rejected: NDArray[np.bool_], ok: NDArray[np.bool_]) -> Confusion:
    return Confusion(
        true_reject=int(np.sum(rejected & ~ok)), false_reject=int(np.sum(rejected & ok)),
        true_accept=int(np.sum(~rejected & ok)), false_accept=int(np.sum(~rejected & ~ok)),
    )


def evaluate(scores: Sequence[Mapping[str, float]], ok: Sequence[bool],
             thresholds: Thresholds) -> Confusion:
    """How `thresholds` judge frames with these scores, against the labels `ok`."""
    names = [limit.score for limit in thresholds.LIMITS]
    values = _matrix(scores, names)
    return _confusion(_rejected(values, thresholds), np.asarray(ok, bool))


def _candidates(column: NDArray[np.float64], lo: float, hi: float) -> NDArray[np.float64]:
    unique = np.unique(column[np.isfinite(column)])
    mids = (unique[1:] + unique[:-1]) / 2.0 if unique.size > 1 else unique
    if mids.size > MAX_CANDIDATES:
        mids = np.quantile(mids, np.linspace(0.0, 1.0, MAX_CANDIDATES))
    ends = [unique[0] - 1e-9, unique[-1] + 1e-9] if unique.size else []
    return np.asarray(np.clip(np.concatenate([mids, ends]), lo, hi), np.float64)


def propose(scores: Sequence[Mapping[str, float]], ok: Sequence[bool],
            start: Thresholds) -> Calibration:
    """Thresholds of `start`'s kind that judge the labelled `scores` best (F1)."""
    if len(scores) != len(ok):
        raise ValueError(f"{len(scores)} score sets but {len(ok)} labels")
    labels = np.asarray(ok, bool)
    if labels.all() or not labels.any():
        raise ValueError("calibration needs both good and bad examples")
    names = [limit.score for limit in start.LIMITS]
    values = _matrix(scores, names)
    current = start
    before = _confusion(_rejected(values, start), labels)
    best_f1 = before.f1
    for _ in range(MAX_PASSES):
        changed = False
        for i, limit in enumerate(start.LIMITS):
            broken = _violations(values, current)
            others = np.delete(broken, i, axis=1).any(axis=1)
            column = values[:, i]
            options = _candidates(column, limit.lo, limit.hi)
            # most lenient first, so ties keep the fewest false rejects
            options = np.sort(options) if limit.bound == "min" else np.sort(options)[::-1]
            chosen, chosen_f1 = getattr(current, limit.key), -1.0
            for value in options:
                hit = column < value if limit.bound == "min" else column > value
                f1 = _confusion(others | hit, labels).f1
                if f1 > chosen_f1 + 1e-12:
                    chosen, chosen_f1 = float(value), f1
            if chosen_f1 > best_f1 + 1e-12:
                current = replace(current, **{limit.key: chosen})
                best_f1 = chosen_f1
                changed = True
        if not changed:
            break
    after = _confusion(_rejected(values, current), labels)
    return Calibration(current, before, after)
