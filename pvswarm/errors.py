"""How a subcommand refuses its input: one line on stderr, `pvswarm <command>: error: ...`,
kept short, and exit status 2."""

from __future__ import annotations

import sys

MAX_MESSAGE_CHARS = 400
USAGE_ERROR = 2


def fail(command: str, message: str) -> int:
    """Print the one-line error for `command` and return the exit status."""
    line = " ".join(message.split())
    if len(line) > MAX_MESSAGE_CHARS:
        line = line[:MAX_MESSAGE_CHARS - 3] + "..."
    sys.stderr.write(f"pvswarm {command}: error: {line}\n")
    return USAGE_ERROR
