"""The bounded readers: each limit refuses in one bounded line, naming where; within the
limits the documents are exactly what the standard parsers make of them."""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path

import pytest

from bounded import (
    MAX_MESSAGE_CHARS,
    InputError,
    Limits,
    clip,
    csv_rows,
    find_non_finite,
    one_line,
    parse_json,
    parse_toml,
    read_bytes,
    read_text,
)

LIMITS = Limits(max_bytes=4096, max_depth=4, max_containers=20, max_values=50,
                max_number_chars=12, max_string_chars=16)


def refusal(call: object, *args: object) -> str:
    with pytest.raises(InputError) as caught:
        call(*args)  # type: ignore[operator]
    message = str(caught.value)
    assert "\n" not in message and len(message) <= MAX_MESSAGE_CHARS
    return message


@pytest.mark.parametrize(("text", "expected"), [
    ("[[[[[1]]]]]", "line 1: nested more than 4 levels deep"),
    ('{"a":\n' + "[" * 6, "line 2: nested more than 4 levels deep"),
    ("[" + ",".join(["[]"] * 21) + "]", "more than 20 arrays and objects"),
    ("[" + ",".join(["1"] * 51) + "]", "more than 50 values"),
    ('{"x":\n 1234567890123}', "line 2: a number of more than 12 characters"),
    ("[1e999]", "'1e999' is too large a number"),
    ("[NaN]", "NaN is not a number"),
    ("[-Infinity]", "-Infinity is not a number"),
    ('{"a": 1,}', "line 1, column 9: not valid JSON"),
])
def test_json_beyond_a_limit_is_refused_where_it_is(text: str, expected: str) -> None:
    assert expected in refusal(parse_json, text, LIMITS)


def test_json_within_the_limits_is_what_json_makes_of_it() -> None:
    text = '\ufeff{"s": "[[[[[[[[[[ 99999999999999999999 \\" ]]", "n": [1.5, -2, {"k": null}]}'
    assert parse_json(text, LIMITS) == json.loads(text[1:])


@pytest.mark.parametrize(("text", "expected"), [
    ("x = [[[[[1]]]]]", "line 1: nested more than 4 levels deep"),
    ("x = {a = {b = {c = {d = {e = 1}}}}}", "nested more than 4 levels deep"),
    ('s = """\n\n"""\nn = 12345678901234', "line 4: a number of more than 12 characters"),
    ("x = ", "not valid TOML"),
])
def test_toml_beyond_a_limit_is_refused_where_it_is(text: str, expected: str) -> None:
    assert expected in refusal(parse_toml, text, LIMITS)


def test_toml_strings_and_comments_do_not_count_as_structure() -> None:
    text = ('a = "[[[[[[ 1234567890123456"\nb = \'{{{{{{\'\nc = """\n[[[[[[\n"""\n'
            "# [[[[[[[[ 12345678901234567\n[t]\nd = 1_000\ne = inf\n")
    assert parse_toml(text, LIMITS) == tomllib.loads(text)


def test_files_are_bounded_before_they_are_read(tmp_path: Path) -> None:
    big = tmp_path / "big"
    big.write_bytes(b"x" * 4097)
    assert "4097 bytes, over the limit of 4096" in refusal(read_text, big, LIMITS)
    assert "not a regular file" in refusal(read_bytes, "/dev/zero", LIMITS)
    assert "cannot read: Is a directory" in refusal(read_text, tmp_path, LIMITS)
    assert "cannot read" in refusal(read_text, tmp_path / "missing", LIMITS)
    assert "NUL byte" in refusal(read_text, "a\0b", LIMITS)
    latin = tmp_path / "latin"
    latin.write_bytes(b"ok\n\xe9t\xe9")
    assert "line 2: not UTF-8 text (byte 3" in refusal(read_text, latin, LIMITS)
    os.chmod(latin, 0o000)
    if os.geteuid() != 0:
        assert "cannot read" in refusal(read_text, latin, LIMITS)


def test_csv_rows_carry_their_line_and_huge_fields_are_refused() -> None:
    assert list(csv_rows('a, b\n"multi\nline",c\n', LIMITS)) == [
        (1, ["a", "b"]), (3, ["multi\nline", "c"])]
    assert "line 2, field 2 of 2: 17 characters" in refusal(
        lambda: list(csv_rows("a,b\nc," + "d" * 17, LIMITS)))
    roomy = Limits(max_bytes=2**20, max_string_chars=2**20)
    assert "line 1: not valid CSV: field larger than field limit" in refusal(
        lambda: list(csv_rows("x" * 131_073, roomy)))


def test_messages_show_values_cut_short_with_their_length() -> None:
    assert clip("short") == "'short'"
    assert clip("x" * 50_000_000) == f"{'x' * 40!r}… (50000000 characters)"
    assert clip(list(range(100))) == "a list of 100 items"
    assert len(one_line("a\nb " * 1000)) == MAX_MESSAGE_CHARS
    assert find_non_finite({"a": {"b": [1.0, float("nan")]}}) == "a.b[1]"
    assert find_non_finite({"a": 1.0, "b": "inf"}) is None
