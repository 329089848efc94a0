"""assess is pure: the same answers from many worker threads at once."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import quality
from quality.synth import Defects, render


def test_concurrent_assessments_match_sequential_ones() -> None:
    frames = [("thermal", render("thermal", 640, 512, seed=s, defects=Defects(motion_px=s)))
              for s in range(6)]
    frames += [("rgb", render("rgb", 640, 480, seed=s)) for s in range(4)]
    expected = [quality.assess(f, k).to_dict() for k, f in frames]
    with ThreadPoolExecutor(max_workers=4) as pool:
        for _ in range(3):
            got = list(pool.map(lambda kf: quality.assess(kf[1], kf[0]).to_dict(), frames))
            assert got == expected
