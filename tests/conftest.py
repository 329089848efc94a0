"""Shared fixtures: free ports on loopback and ownership of every child process."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.support import ProcessGroup, process_group


@pytest.fixture
def procs() -> Iterator[ProcessGroup]:
    """Child processes started through this fixture are killed when the test ends."""
    with process_group() as group:
        yield group
