"""Point plans get exactly the allocations they got before work units could be passes
(`tests/auction/point_plans.py` pins them), for both plugins and the orphaned re-auction."""

from __future__ import annotations

import json

import pytest

from auction.messages import StartAuction
from tests.auction.point_plans import PINNED, cases, results

PINS = json.loads(PINNED.read_text())
CASES = list(cases())


def test_every_case_is_pinned() -> None:
    assert sorted(PINS) == sorted(name for name, _ in CASES)


@pytest.mark.parametrize(("name", "start"), CASES, ids=[name for name, _ in CASES])
def test_a_point_plan_gets_the_allocation_it_always_got(name: str, start: StartAuction) -> None:
    assert results(start) == PINS[name]
