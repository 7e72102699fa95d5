"""A strict YAML parser for configuration files: the one place raw text becomes plain data.

PyYAML's SafeLoader expands aliases (a 511-byte alias bomb grows to gigabytes), lets a
duplicate key silently win, recurses without a bound, and follows YAML 1.1 (`1e-3` is a
string, `yes` is true, `1:30` is 90). This loader rejects anchors, aliases and duplicate
keys, bounds nesting depth and input size, and resolves scalars by the YAML 1.2 core schema.
Every failure is a `StrictYamlError` with a one-line message.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

MAX_BYTES = 1_000_000  # a scenario is a few hundred bytes; this bounds parse time and memory
MAX_DEPTH = 32  # mappings/lists inside each other


class StrictYamlError(Exception):
    """Input that is not acceptable YAML text; the message is one line."""


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader without aliases, duplicate keys or unbounded nesting; YAML 1.2 core scalars."""

    yaml_implicit_resolvers: dict = {}

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise StrictYamlError(f"line {mark.line + 1}: YAML aliases (*name) are not supported")
        event = self.peek_event()
        if getattr(event, "anchor", None) is not None:
            raise StrictYamlError(f"line {event.start_mark.line + 1}: YAML anchors (&name) are not supported")
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise StrictYamlError(f"line {event.start_mark.line + 1}: nested deeper than {MAX_DEPTH} levels")
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:
                raise StrictYamlError(f"line {key_node.start_mark.line + 1}: a mapping key must be a scalar") from None
            if duplicate:
                raise StrictYamlError(f"line {key_node.start_mark.line + 1}: duplicate key {short_repr(key)}")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node) -> int:
        text = self.construct_scalar(node)
        sign, digits = (-1, text[1:]) if text[:1] == "-" else (1, text.lstrip("+"))
        base = {"0x": 16, "0o": 8}.get(digits[:2], 10)
        return sign * int(digits[2:] if base != 10 else digits, base)


# YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1032-tag-resolution): no 1.1 forms.
_RESOLVERS = [
    ("tag:yaml.org,2002:null", r"^(?:~|null|Null|NULL|)$", ["~", "n", "N", ""]),
    ("tag:yaml.org,2002:bool", r"^(?:true|True|TRUE|false|False|FALSE)$", list("tTfF")),
    ("tag:yaml.org,2002:int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$", list("-+0123456789")),
    ("tag:yaml.org,2002:float",
     r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
     r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$", list("-+.0123456789")),
]
for _tag, _pattern, _first in _RESOLVERS:
    _StrictLoader.add_implicit_resolver(_tag, re.compile(_pattern), _first)
_StrictLoader.add_constructor("tag:yaml.org,2002:int", _StrictLoader.construct_yaml_int)


def short_repr(value: Any, limit: int = 80) -> str:
    """repr(value) cut to `limit` characters: error messages never print a huge value."""
    if isinstance(value, (list, dict, tuple, set)) and len(value) > limit:
        return f"<{type(value).__name__} of {len(value)} items>"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def parse_text(text: str) -> Any:
    """Parses one YAML document from text; raises StrictYamlError with a one-line message."""
    if len(text) > MAX_BYTES:
        raise StrictYamlError(f"larger than {MAX_BYTES} characters")
    if "\x00" in text:
        raise StrictYamlError("contains NUL characters (a binary file?)")
    try:
        return yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass
    except yaml.MarkedYAMLError as err:
        where = f"line {err.problem_mark.line + 1}" if err.problem_mark else "syntax"
        raise StrictYamlError(f"invalid YAML ({where}): {_one_line(err.problem or err)}") from None
    except yaml.YAMLError as err:
        raise StrictYamlError(f"invalid YAML: {_one_line(err)}") from None
    except (ValueError, TypeError, OverflowError, IndexError) as err:  # explicit tags such as `!!float abc`
        raise StrictYamlError(f"invalid YAML value: {_one_line(err)}") from None
    except RecursionError:
        raise StrictYamlError("nested too deeply") from None


def parse_bytes(raw: bytes) -> Any:
    """Parses a file's bytes: bounded size, no NULs, UTF-8 (a BOM is allowed)."""
    if len(raw) > MAX_BYTES:
        raise StrictYamlError(f"larger than {MAX_BYTES} bytes")
    if b"\x00" in raw:
        raise StrictYamlError("contains NUL bytes (a binary file?)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise StrictYamlError(f"not UTF-8 text (byte {err.start})") from None
    return parse_text(text)


def _one_line(what: Any) -> str:
    return " ".join(str(what).split())[:160]
