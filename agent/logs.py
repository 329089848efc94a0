"""Process-wide structlog configuration: readable console on a TTY, JSON lines otherwise.

Under systemd (stderr is the journal, JOURNAL_STREAM names it) each JSON line starts with a
syslog priority prefix such as `<4>`, which journald strips and files as the entry's
priority, so `journalctl -u pvswarm-agent -p warning` works. Context bound with
structlog (drone_id, auction_id, waypoint) appears as top-level JSON keys:
`journalctl -u pvswarm-agent -o cat | jq 'select(.auction_id == "d1-17")'`.
"""

from __future__ import annotations

import logging
import os
import sys
from typing import Literal

import structlog

LogFormat = Literal["auto", "console", "json"]

# sd-daemon(3) priorities by structlog level name.
_PRIORITY = {"debug": 7, "info": 6, "warning": 4, "warn": 4, "error": 3, "exception": 3,
             "critical": 2}


def stderr_is_journal() -> bool:
    """True when systemd connected stderr to the journal (JOURNAL_STREAM = "dev:inode")."""
    expected = os.environ.get("JOURNAL_STREAM", "")
    try:
        info = os.fstat(sys.stderr.fileno())
    except (OSError, ValueError, AttributeError):
        return False
    return expected == f"{info.st_dev}:{info.st_ino}"


class JournalPrefixed:
    """Wraps a renderer: prefixes each line with its syslog priority for journald."""

    def __init__(self, renderer: structlog.types.Processor) -> None:
        self._renderer = renderer

    def __call__(
        self, logger: object, method_name: str, event_dict: structlog.types.EventDict
    ) -> str:
        level = str(event_dict.get("level", method_name)).lower()
        line = self._renderer(logger, method_name, event_dict)
        if isinstance(line, bytes):
            line = line.decode()
        return f"<{_PRIORITY.get(level, 6)}>{line}"


class _CurrentStderr:
    """Whatever `sys.stderr` is at the time of writing (a test or a daemon may replace it)."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()


def configure_logging(fmt: LogFormat = "auto", level: str | int = "INFO") -> None:
    """Configure structlog once for this process; log lines go to stderr."""
    if isinstance(level, str):
        level = logging.getLevelNamesMapping().get(level.upper(), logging.INFO)
    if fmt == "auto":
        fmt = "console" if sys.stderr.isatty() and "JOURNAL_STREAM" not in os.environ else "json"
    shared: list[structlog.types.Processor] = [
        structlog.contextvars.merge_contextvars,
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
        structlog.processors.StackInfoRenderer(),
    ]
    renderer: structlog.types.Processor
    if fmt == "json":
        shared.append(structlog.processors.format_exc_info)
        renderer = structlog.processors.JSONRenderer()
        if stderr_is_journal():
            renderer = JournalPrefixed(renderer)
    else:
        renderer = structlog.dev.ConsoleRenderer(colors=sys.stderr.isatty())
    structlog.configure(
        processors=[*shared, renderer],
        wrapper_class=structlog.make_filtering_bound_logger(level),
        logger_factory=structlog.PrintLoggerFactory(file=_CurrentStderr()),  # type: ignore[arg-type]
        cache_logger_on_first_use=False,
    )
