"""The one error the bounded readers raise, and how offending values are shown in it."""

from __future__ import annotations

MAX_MESSAGE_CHARS = 300
CLIP_CHARS = 40


def clip(value: object, chars: int = CLIP_CHARS) -> str:
    """`repr(value)`, cut to about `chars` characters (with the full length) when longer."""
    if isinstance(value, str | bytes) and len(value) > chars:
        unit = "characters" if isinstance(value, str) else "bytes"
        return f"{value[:chars]!r}… ({len(value)} {unit})"
    if isinstance(value, list | tuple | dict) and len(value) > chars:
        return f"a {type(value).__name__} of {len(value)} items"
    text = repr(value)
    return text if len(text) <= chars + 2 else f"{text[:chars]}… ({len(text)} characters)"


def one_line(text: str) -> str:
    """`text` on one line of at most MAX_MESSAGE_CHARS characters (cut with an ellipsis)."""
    line = " ".join(text.split())
    return line if len(line) <= MAX_MESSAGE_CHARS else line[: MAX_MESSAGE_CHARS - 1] + "…"


class InputError(ValueError):
    """Input refused; `location` says where in it ("" for the whole), `reason` what is wrong.

    `str()` is one line of at most MAX_MESSAGE_CHARS characters: "LOCATION: REASON".
    """

    def __init__(self, reason: str, location: str = "") -> None:
        self.reason = reason
        self.location = location
        super().__init__(one_line(f"{location}: {reason}" if location else reason))
