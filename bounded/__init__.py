"""Readers for files from outside: bounded before they are parsed, refused in one clear line.

Mission plans, plant outlines, agent and operator configs and threshold files come from
people and tools we do not control. Python's parsers trust their input: 5000 nested `[`
overflow the JSON parser's recursion, a 5000-digit integer raises deep inside `int()`, a
50 MB file is read whole before anything is checked. Everything here checks the cheap
bounds first (size, then structure, in C-speed passes) and only then parses:

    from bounded import Limits, InputError, read_text, parse_json

    limits = Limits(max_bytes=8 * 2**20)
    doc = parse_json(read_text(path, limits), limits)   # InputError on anything wrong

* `read_text(path, limits)`: refuses what is not a regular file, larger than `max_bytes`,
  or not UTF-8 (naming the first bad byte), without reading more than `max_bytes + 1`;
  `read_bytes` the same for binary files, `decode_text` the decoding for bytes in hand.
* `parse_json(text, limits)` / `parse_toml(text, limits)`: refuse nesting deeper than
  `max_depth`, more than `max_containers` arrays and objects (tables), more than
  `max_values` values, a number literal longer than `max_number_chars`, NaN, infinities and
  numbers that overflow to them (JSON; TOML's `inf`/`nan` are left to the caller, which
  knows the key: see `find_non_finite`).
* `csv_rows(text, limits)`: rows with their line numbers; a field longer than
  `max_string_chars` or a malformed line is refused with its line number.
* `clip(value)`: the repr of a value for an error message, cut to a few dozen characters
  with its full length, so a 50 MB id never ends up in a log line; `one_line(text)` makes
  any message one line of at most `MAX_MESSAGE_CHARS`.

`InputError.location` says where (`line 3`, `line 3, column 5`); the message never holds
more than `MAX_MESSAGE_CHARS` characters. The module depends on the standard library only.
"""

from bounded.errors import MAX_MESSAGE_CHARS, InputError, clip, one_line
from bounded.structured import csv_rows, find_non_finite, parse_json, parse_toml
from bounded.text import Limits, decode_text, read_bytes, read_text

__all__ = [
    "MAX_MESSAGE_CHARS",
    "InputError",
    "Limits",
    "clip",
    "csv_rows",
    "decode_text",
    "find_non_finite",
    "one_line",
    "parse_json",
    "parse_toml",
    "read_bytes",
    "read_text",
]
