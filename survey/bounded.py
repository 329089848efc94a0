"""Decoding JSON and XML text within the bounds of `survey.limits`: size, nesting depth,
number length, no NaN/Infinity, no XML entities or external references. Pure: text in, a
decoded tree out, or MalformedInput with the reason."""

from __future__ import annotations

import json
import re
from typing import Any

from lxml import etree

from survey.limits import MAX_FILE_BYTES, MAX_NESTING_DEPTH, MAX_NUMBER_CHARS

_DECLARATION = re.compile(rb"<!(doctype|entity)", re.IGNORECASE)


class MalformedInput(ValueError):
    """Text that is not the format it claims to be, or breaks one of the bounds."""


def check_size(size: int) -> None:
    if size > MAX_FILE_BYTES:
        raise MalformedInput(f"{size} bytes is more than the {MAX_FILE_BYTES} a plant or plan "
                             "file may have")


def _bounded(text: str) -> str:
    if len(text) > MAX_NUMBER_CHARS:
        raise MalformedInput(f"number {text[:16]}... has more than {MAX_NUMBER_CHARS} "
                             "characters")
    return text


def _no_constant(text: str) -> float:
    raise MalformedInput(f"{text} is not a JSON number")


def _depth(doc: Any) -> int:
    deepest = 0
    stack: list[tuple[Any, int]] = [(doc, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict | list):
            deepest = max(deepest, depth)
            if depth > MAX_NESTING_DEPTH:
                break
            children = node.values() if isinstance(node, dict) else node
            stack.extend((child, depth + 1) for child in children
                         if isinstance(child, dict | list))
    return deepest


def load_json(text: str) -> Any:
    """Decode JSON text."""
    check_size(len(text))
    try:
        doc = json.loads(text, parse_float=lambda s: float(_bounded(s)),
                         parse_int=lambda s: int(_bounded(s)), parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise MalformedInput(f"not valid JSON (line {exc.lineno}, column {exc.colno}): "
                             f"{exc.msg}") from None
    except RecursionError:
        raise MalformedInput(f"nested deeper than {MAX_NESTING_DEPTH} levels") from None
    if _depth(doc) > MAX_NESTING_DEPTH:
        raise MalformedInput(f"nested deeper than {MAX_NESTING_DEPTH} levels")
    return doc


def load_xml(data: bytes) -> Any:
    """Parse XML bytes into an lxml element: no DTD, no entities, no network, bounded depth."""
    check_size(len(data))
    if _DECLARATION.search(data):
        raise MalformedInput("XML with a DOCTYPE or entities is not accepted")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             huge_tree=False, remove_comments=True, remove_pis=True)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise MalformedInput(f"not valid XML: {exc}") from None
    if root is None:
        raise MalformedInput("empty XML document")
    depth = 0
    for event, _ in etree.iterwalk(root, events=("start", "end")):
        depth += 1 if event == "start" else -1
        if depth > MAX_NESTING_DEPTH:
            raise MalformedInput(f"XML nested deeper than {MAX_NESTING_DEPTH} elements")
    return root
