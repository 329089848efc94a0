"""Threshold proposals from labelled scores, and precision/recall bookkeeping."""

from __future__ import annotations

import pytest

import quality
from quality.calibrate import Confusion, evaluate, propose


def _scores(sharpness: float, dynamic_range: float = 100.0) -> dict[str, float]:
    return {"sharpness": sharpness, "dynamic_range": dynamic_range,
            "clipped_high": 0.0, "clipped_low": 0.0}


def test_precision_and_recall_count_rejections_as_positives() -> None:
    c = Confusion(true_reject=8, false_reject=2, true_accept=9, false_accept=1)
    assert (c.precision, round(c.recall, 4)) == (0.8, round(8 / 9, 4))
    assert Confusion(0, 0, 5, 0).precision == 1.0


def test_evaluate_applies_every_threshold() -> None:
    scores = [_scores(0.9), _scores(0.2), _scores(0.9, dynamic_range=3.0)]
    c = evaluate(scores, [True, False, False], quality.ThermalThresholds())
    assert (c.true_reject, c.false_reject, c.true_accept, c.false_accept) == (2, 0, 1, 0)


def test_propose_moves_a_threshold_between_good_and_bad_examples() -> None:
    good = [_scores(0.30 + 0.01 * i) for i in range(10)]  # a soft camera: all below 0.45
    bad = [_scores(0.10 + 0.01 * i) for i in range(10)]
    start = quality.ThermalThresholds()
    result = propose(good + bad, [True] * 10 + [False] * 10, start)
    assert result.before.false_reject == 10
    assert 0.19 < result.thresholds.min_sharpness < 0.30
    assert (result.after.precision, result.after.recall) == (1.0, 1.0)
    assert result.thresholds.min_dynamic_range == start.min_dynamic_range


def test_propose_needs_both_labels_and_matching_lengths() -> None:
    with pytest.raises(ValueError, match="both good and bad"):
        propose([_scores(0.5)], [True], quality.ThermalThresholds())
    with pytest.raises(ValueError, match="labels"):
        propose([_scores(0.5)], [True, False], quality.ThermalThresholds())
