"""The suite's file order under xdist: longest files first, each file's tests kept together."""

from __future__ import annotations

from dataclasses import dataclass

from tests.scheduling import FAST_TEST_S, SLOW_TEST_S, estimates, longest_first


@dataclass(frozen=True)
class Item:
    nodeid: str
    slow: bool = False

    def get_closest_marker(self, name: str) -> object | None:
        return object() if self.slow and name == "slow" else None


UNIT = [Item("tests/a/test_units.py::test_one"), Item("tests/a/test_units.py::test_two")]
SIM = [Item("tests/b/test_sim.py::test_run", slow=True)]
PROPS = [Item("tests/c/test_props.py::test_p1"), Item("tests/c/test_props.py::test_p2")]


def test_untimed_files_count_by_their_slow_tests() -> None:
    assert estimates([*UNIT, *SIM], {}) == {"tests/a/test_units.py": 2 * FAST_TEST_S,
                                            "tests/b/test_sim.py": SLOW_TEST_S}
    assert [i.nodeid for i in longest_first([*UNIT, *SIM], {})] == [
        SIM[0].nodeid, UNIT[0].nodeid, UNIT[1].nodeid]


def test_a_timed_file_counts_by_its_last_time() -> None:
    timed = {"tests/c/test_props.py": 90.0, "tests/a/test_units.py": 0.5}
    order = longest_first([*UNIT, *SIM, *PROPS], timed)
    assert order == [*PROPS, *SIM, *UNIT]


def test_ties_keep_the_collection_order_and_files_stay_whole() -> None:
    mixed = [UNIT[0], PROPS[0], UNIT[1], PROPS[1]]
    order = longest_first(mixed, {})
    assert order == [UNIT[0], UNIT[1], PROPS[0], PROPS[1]]
