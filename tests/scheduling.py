"""Test files ordered longest first, so `pytest -n 2 --dist loadfile` ends both workers together.

With `--dist loadfile` each file is one unit of work, handed to whichever worker asks next in
the order of the collection. pytest-xdist by default reorders that queue by the number of tests
per file, which queues the end-to-end files (one to six long runs each) last: a 50 s sim that
starts when the other worker has nothing left keeps the whole run waiting. Longest first is the
classic fix (LPT scheduling). A file's length is what it took in the last run that timed it
(kept in pytest's cache); a file not timed yet counts by its tests marked `slow`, which is
where the time goes.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from typing import Protocol, TypeVar

import pytest

DURATIONS_KEY = "pvswarm/file-durations"
SLOW_TEST_S = 20.0  # what a test marked slow takes, for a file not timed yet
FAST_TEST_S = 0.05


class Collected(Protocol):
    """What the ordering needs of a collected test."""

    @property
    def nodeid(self) -> str: ...

    def get_closest_marker(self, name: str) -> object | None: ...


T = TypeVar("T", bound=Collected)


def file_of(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def estimates(items: Iterable[Collected], timed: Mapping[str, float]) -> dict[str, float]:
    """Seconds each file is expected to take: as last timed, else from its slow tests."""
    guess: dict[str, float] = defaultdict(float)
    for item in items:
        slow = item.get_closest_marker("slow") is not None
        guess[file_of(item.nodeid)] += SLOW_TEST_S if slow else FAST_TEST_S
    return {name: timed.get(name, guessed) for name, guessed in guess.items()}


def longest_first(items: Sequence[T], timed: Mapping[str, float]) -> list[T]:
    """The items, whole files in descending expected time; ties and each file keep their order."""
    expected = estimates(items, timed)
    first_seen: dict[str, int] = {}
    for item in items:
        first_seen.setdefault(file_of(item.nodeid), len(first_seen))
    return sorted(items, key=lambda i: (-expected[file_of(i.nodeid)],
                                        first_seen[file_of(i.nodeid)]))


def stored_times(config: pytest.Config) -> dict[str, float]:
    """Each file's seconds as the last run that ran it kept them (none without the cache)."""
    cache = getattr(config, "cache", None)
    stored = cache.get(DURATIONS_KEY, {}) if cache is not None else {}
    if not isinstance(stored, dict):
        return {}
    return {str(k): float(v) for k, v in stored.items() if isinstance(v, int | float)}


class FileTimes:
    """Orders the collection, adds up each file's time in this run and keeps it at the end."""

    def __init__(self, config: pytest.Config) -> None:
        self.config = config
        self.spent: dict[str, float] = defaultdict(float)

    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:
        items[:] = longest_first(items, stored_times(self.config))

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        self.spent[file_of(report.nodeid)] += report.duration

    def pytest_sessionfinish(self) -> None:
        # Only the controller (or a run without xdist) writes: it sees every worker's reports.
        cache = getattr(self.config, "cache", None)
        if cache is None or hasattr(self.config, "workerinput") or not self.spent:
            return
        kept = stored_times(self.config)
        kept.update({name: round(seconds, 2) for name, seconds in self.spent.items()})
        cache.set(DURATIONS_KEY, kept)


def pytest_configure(config: pytest.Config) -> None:
    # The queue must follow the collection's order, not xdist's count of tests per file.
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False
    config.pluginmanager.register(FileTimes(config), "pvswarm-file-times")
