"""Shared fixtures: free ports on loopback and ownership of every child process."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import structlog

from tests.support import ProcessGroup, process_group

pytest_plugins = ["tests.scheduling"]  # longest files first under xdist


@pytest.fixture
def procs() -> Iterator[ProcessGroup]:
    """Child processes started through this fixture are killed when the test ends."""
    with process_group() as group:
        yield group


@pytest.fixture(autouse=True)
def _fresh_logging() -> Iterator[None]:
    """A test that configures logging (a CLI run in-process) leaves no trace for the next."""
    yield
    structlog.reset_defaults()
