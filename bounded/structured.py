"""JSON, TOML and CSV text parsed only after its structure was checked against the limits.

The pre-scan empties strings (and blanks TOML comments), keeping line breaks so a line in it
is the same line in the text, then counts with C-speed string operations: containers and
values first, so the one Python-level loop (nesting depth over the brackets alone) is bounded
by `max_containers`. JSON strings hold no line breaks, so they become `""`: a copy a third
of the text's size at most, not a second text (plans may be megabytes; configs are small).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import tomllib
from collections.abc import Iterator
from typing import Any

from bounded.errors import InputError, clip
from bounded.text import Limits

_JSON_STRING = re.compile(r'"[^"\\\n]*(?:\\.[^"\\\n]*)*"')
_TOML_STRING_OR_COMMENT = re.compile(
    r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"[^"\\\n]*(?:\\.[^"\\\n]*)*"|\'[^\'\n]*\'|#[^\n]*'
)
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")
_NOT_NEWLINE = re.compile(r"[^\n]")
_OPENERS = frozenset("[{")


def _blank(match: re.Match[str]) -> str:
    text = match.group()
    return _NOT_NEWLINE.sub(" ", text) if "\n" in text else " " * len(text)


def _line_of(text: str, offset: int) -> str:
    return f"line {text.count(chr(10), 0, offset) + 1}"


def _check_structure(skeleton: str, limits: Limits, number: re.Pattern[str]) -> None:
    """Refuse too many containers or values, too deep nesting, too long numbers."""
    containers = skeleton.count("[") + skeleton.count("{")
    if containers > limits.max_containers:
        raise InputError(f"more than {limits.max_containers} arrays and objects")
    values = containers + skeleton.count(",")
    if values > limits.max_values:
        raise InputError(f"more than {limits.max_values} values")
    long_number = number.search(skeleton)
    if long_number is not None:
        raise InputError(f"a number of more than {limits.max_number_chars} characters "
                         f"({clip(long_number.group())})", _line_of(skeleton, long_number.start()))
    depth = 0
    for offset, char in enumerate(_NOT_BRACKET.sub("", skeleton)):
        depth = depth + 1 if char in _OPENERS else max(0, depth - 1)
        if depth > limits.max_depth:
            where = _nth_bracket(skeleton, offset)
            raise InputError(f"nested more than {limits.max_depth} levels deep",
                             _line_of(skeleton, where))


def _nth_bracket(skeleton: str, index: int) -> int:
    seen = -1
    for match in re.finditer(r"[\[\]{}]", skeleton):
        seen += 1
        if seen == index:
            return match.start()
    return len(skeleton)


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise InputError(f"{clip(text)} is too large a number")
    return value


def _no_constant(name: str) -> Any:
    raise InputError(f"{name} is not a number this file may hold")


def parse_json(text: str, limits: Limits) -> Any:
    """The JSON document in `text` (a BOM is ignored); InputError on anything out of bounds."""
    text = text.removeprefix("\ufeff")
    skeleton = _JSON_STRING.sub('""', text)
    _check_structure(skeleton, limits,
                     re.compile(rf"[-+0-9.eE]{{{limits.max_number_chars + 1},}}"))
    try:
        return json.loads(text, parse_float=_finite_float, parse_constant=_no_constant)
    except InputError:
        raise
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}",
                         f"line {exc.lineno}, column {exc.colno}") from None
    except RecursionError:
        raise InputError(f"nested more than {limits.max_depth} levels deep") from None
    except ValueError as exc:  # e.g. an integer beyond int()'s digit limit
        raise InputError(f"not usable JSON: {exc}") from None


def parse_toml(text: str, limits: Limits) -> dict[str, Any]:
    """The TOML document in `text`; InputError on anything out of bounds."""
    skeleton = _TOML_STRING_OR_COMMENT.sub(_blank, text)
    _check_structure(skeleton, limits,
                     re.compile(rf"[0-9][0-9_]{{{limits.max_number_chars},}}"))
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"nested more than {limits.max_depth} levels deep") from None
    except ValueError as exc:
        raise InputError(f"not usable TOML: {exc}") from None


def csv_rows(text: str, limits: Limits) -> Iterator[tuple[int, list[str]]]:
    """(line number, stripped cells) of every CSV row; InputError for a bad or huge field."""
    reader = csv.reader(io.StringIO(text.removeprefix("\ufeff")))
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            raise InputError(f"not valid CSV: {exc}", f"line {reader.line_num}") from None
        for index, cell in enumerate(row):
            if len(cell) > limits.max_string_chars:
                raise InputError(f"{len(cell)} characters, over {limits.max_string_chars}",
                                 f"line {reader.line_num}, field {index + 1} of {len(row)}")
        yield reader.line_num, [cell.strip() for cell in row]


def find_non_finite(value: Any, path: str = "") -> str | None:
    """The dotted key path of the first NaN or infinity inside `value`, None if there is none."""
    if isinstance(value, float):
        return path if not math.isfinite(value) else None
    if isinstance(value, dict):
        for key, item in value.items():
            found = find_non_finite(item, f"{path}.{key}" if path else str(key))
            if found is not None:
                return found
    elif isinstance(value, list):
        for index, item in enumerate(value):
            found = find_non_finite(item, f"{path}[{index}]")
            if found is not None:
                return found
    return None
