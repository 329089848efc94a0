"""Auction tests: log warnings only (thousands of simulated auctions stay fast), and undo any
logging set-up a CLI test made, so no later test writes to a closed capture file."""

from __future__ import annotations

import logging
from collections.abc import Iterator

import pytest
import structlog


def _quiet() -> None:
    structlog.reset_defaults()
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))


_quiet()


@pytest.fixture(autouse=True)
def quiet_logs() -> Iterator[None]:
    _quiet()
    yield
    _quiet()
