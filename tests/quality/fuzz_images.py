"""Decode and score COUNT mutated image files in this process; print one JSON line of counts.

`python -m tests.quality.fuzz_images --count 5000 --seed 1 [--keep DIR]`: every input must
end as a frame (scored) or an ImageReadError; anything else is a crash, counted and, with
--keep, written to DIR for a regression test. Also reports the peak RSS of this process and
the longest single input, so the test can bound both.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import time
from pathlib import Path

import quality
from quality.io import ImageReadError, decode_frame
from tests.quality.hostile_images import mutate, seed_images


def _judge(data: bytes, name: str) -> str:
    """'scored' or 'refused' (an ImageReadError, or assess's ValueError: too small to judge)."""
    try:
        frame = decode_frame(data, "auto", name)
    except ImageReadError:
        return "refused"
    try:
        quality.assess(frame.pixels, frame.kind)
    except ValueError:
        return "refused"
    return "scored"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--count", type=int, default=5000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--keep", type=Path, default=None)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    seeds = list(seed_images().items())
    outcome = {"scored": 0, "refused": 0, "crashed": 0}
    crashes: list[str] = []
    longest = 0.0
    for index in range(args.count):
        name, data = rng.choice(seeds)
        mutated = mutate(rng, data)
        started = time.perf_counter()
        try:
            outcome[_judge(mutated, f"{index}-{name}")] += 1
        except Exception as exc:  # the whole point: count and keep whatever escapes
            outcome["crashed"] += 1
            crashes.append(f"{index}-{name}: {type(exc).__name__}: {exc}"[:300])
            if args.keep is not None:
                args.keep.mkdir(parents=True, exist_ok=True)
                (args.keep / f"{index}-{name}").write_bytes(mutated)
        longest = max(longest, time.perf_counter() - started)
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({**outcome, "crashes": crashes[:20], "peak_rss_mib": peak_kib / 1024,
                      "longest_s": round(longest, 3)}))


if __name__ == "__main__":
    main()
