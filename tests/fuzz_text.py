"""A seeded mutator for text formats (plans, configs): the fuzz suites' common tool."""

from __future__ import annotations

import random
from collections.abc import Sequence


def mutate_text(rng: random.Random, text: str, pieces: Sequence[str], single: str, *,
                changes: int = 4) -> str:
    """One to `changes` edits of `text`: a piece of the format (or of an attack) inserted, a
    run deleted, a slice repeated many times, one character replaced from `single`, or the
    rest cut off."""
    chars = list(text)
    for _ in range(rng.randint(1, changes)):
        at = rng.randrange(len(chars) + 1)
        roll = rng.random()
        if roll < 0.4:
            chars[at:at] = list(rng.choice(pieces))
        elif roll < 0.6 and chars:
            del chars[at:at + rng.randint(1, 8)]
        elif roll < 0.75 and chars:
            chars[at:at] = chars[at:at + rng.randint(1, 80)] * rng.randint(1, 30)
        elif roll < 0.93 and chars:
            chars[min(at, len(chars) - 1)] = rng.choice(single)
        else:
            del chars[at:]
    return "".join(chars)
