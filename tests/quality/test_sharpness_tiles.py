"""Tile borders do not change a tile's sharpness: an edge just past a border is no blur.

A clean vertical step edge (optics sigma 1 px) is put at sub-pixel positions around the
border between the first two tile columns. Every tile that holds enough of the edge to
vote must score as a tile holding the whole edge does; the former measure, which did not
match the tile borders between its two scales, scored the tile holding only the edge's
coarse tail 0 (and that tile still voted).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from quality import sharpness

HEIGHT, WIDTH = 128, 160  # 4 × 5 tiles of 31 derivative columns: a border at x ≈ 32
POSITIONS = [28.0 + 0.5 * i for i in range(16)]


def _edge(x0: float) -> NDArray[np.float32]:
    x = np.arange(WIDTH, dtype=np.float64)
    profile = 50.0 * (1.0 + np.vectorize(math.erf)((x - x0) / math.sqrt(2.0)))
    return np.ascontiguousarray(np.broadcast_to(profile, (HEIGHT, WIDTH)), np.float32)


def _worst_voting_tile(x0: float, spread: bool) -> float:
    # quantile 0: the worst of the tiles that vote
    return sharpness.measure(_edge(x0), min_tile_energy=sharpness.MIN_TILE_ENERGY_THERMAL,
                             tile_quantile=0.0, spread=spread).score


def test_the_grid_puts_a_tile_border_among_the_positions() -> None:
    assert sharpness.tile_grid(HEIGHT, WIDTH) == (4, 5)


@pytest.mark.parametrize("x0", POSITIONS)
def test_an_edge_scores_the_same_wherever_it_lies_against_a_tile_border(x0: float) -> None:
    whole = _worst_voting_tile(WIDTH / 2 + 0.25, spread=True)  # mid-frame, inside a tile
    assert 0.5 < whole < 1.0
    assert _worst_voting_tile(x0, spread=True) == pytest.approx(whole, abs=0.03)


def test_the_former_measure_read_an_edge_past_a_border_as_blur() -> None:
    worst = min(_worst_voting_tile(x0, spread=False) for x0 in POSITIONS)
    assert worst < 0.1
