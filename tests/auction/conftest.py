"""Auction tests: keep log output to warnings so thousands of simulated auctions stay fast."""

from __future__ import annotations

import logging

import structlog

structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
