"""Strict YAML -> dataclass loading, in the style of Drake's `yaml_load_typed`.

Why not `pydrake.common.yaml.yaml_load_typed` itself: tried with drake 1.51.1 on a nested
dataclass, loaded from a file, it reports an unknown key as "The fields ['gyro_nois'] were
unknown to the schema" and a wrong type as "could not convert string to float: 'fast'" --
neither names the file, the key path (imu.gyro_nois) or the allowed keys, and it accepts
`.nan` for a float and has no place for range checks. The CLI contract wants one line naming
the file, the full key path and what is allowed, and every range checked, so the walk (and the
`check()` hook below) is done here. Supported
field types: dataclasses, float, int, bool, str, list[T], dict[str, T], Optional[T] and
Literal[...]. A dataclass may define `check(self) -> list[tuple[str, str]]` returning
(key, problem) pairs for impossible values; they are raised with the key path prefixed. A field
with `metadata={FROM: "<key>"}` is not a key of the file: its value is the one written at <key>
(one place for one setting), filled in by the loader that owns <key>.
Every number must be finite (NaN and inf are errors everywhere) and every string at most
MAX_TEXT characters; error messages print values cut short (see strict_yaml.short_repr).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from hybrid_drake.config.strict_yaml import MAX_BYTES, StrictYamlError, parse_bytes, parse_text, short_repr

T = TypeVar("T")
MAX_TEXT = 1000  # characters in any string field
MAX_INT = 2**63  # |int| beyond this is never a meaningful setting
FROM = "hybrid_drake.from"  # dataclass field metadata: the key this field's value is written at
# `--set` keys: dotted names, each optionally followed by [index]s.
_SET_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\[[0-9]{1,6}\])*(\.[A-Za-z_][A-Za-z0-9_]*(\[[0-9]{1,6}\])*)*")


class ConfigError(Exception):
    """A configuration problem: which file, which key, what is wrong and what is allowed."""

    def __init__(self, file: str | Path | None, key: str, message: str):
        key, message = _clip(key, 120), _clip(" ".join(message.split()), 400)  # one bounded line
        self.file, self.key, self.message = str(file) if file else "<input>", key, message
        super().__init__(f"{self.file}: {key or '<top>'}: {message}")


def _clip(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (list, tuple):
        return "a list"
    if origin is dict:
        return "a mapping"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(tp, str(tp))


def _is_optional(tp: Any) -> tuple[bool, Any]:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return True, args[0]
    return False, tp


def _convert(tp: Any, value: Any, key: str, file: str | None) -> Any:
    optional, inner = _is_optional(tp)
    if value is None:
        if optional:
            return None
        raise ConfigError(file, key, f"must be {_type_name(inner)}, got null")
    tp = inner
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _load(tp, value, key, file)
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(file, key, f"{short_repr(value)} is not allowed; allowed: {', '.join(map(str, allowed))}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, list):
            raise ConfigError(file, key, f"must be a list, got {short_repr(value)}")
        (item_tp,) = typing.get_args(tp)[:1]
        return [_convert(item_tp, v, f"{key}[{i}]", file) for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(file, key, f"must be a mapping, got {short_repr(value)}")
        _, val_tp = typing.get_args(tp)
        return {str(k): _convert(val_tp, v, f"{key}.{k}", file) for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(file, key, f"must be true or false, got {short_repr(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(file, key, f"must be an integer, got {short_repr(value)}")
        if abs(value) > MAX_INT:
            raise ConfigError(file, key, f"{short_repr(value)} is out of range")
        return value
    if tp is float:
        return _finite(value, key, file)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(file, key, f"must be a string, got {short_repr(value)}")
        if len(value) > MAX_TEXT:
            raise ConfigError(file, key, f"must be at most {MAX_TEXT} characters, got {len(value)}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"unsupported schema type {tp!r} at {key}")


def _finite(value: Any, key: str, file: str | None) -> float:
    """A float from an int or float; NaN, inf and ints too large for a float are errors."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(file, key, f"must be a number, got {short_repr(value)}")
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        raise ConfigError(file, key, f"must be a finite number, got {short_repr(value)}")
    return out


def _load(cls: type[T], data: Any, prefix: str, file: str | None) -> T:
    if not isinstance(data, dict):
        raise ConfigError(file, prefix, f"must be a mapping, got {short_repr(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if FROM not in f.metadata}
    derived = {f.name: f.metadata[FROM] for f in dataclasses.fields(cls) if FROM in f.metadata}
    for k in data:
        if k in derived:
            key = f"{prefix}.{k}" if prefix else str(k)
            raise ConfigError(file, key, f"is not set here: it is `{derived[k]}` (one place for it)")
    unknown = [k for k in data if k not in fields]
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else str(unknown[0])
        raise ConfigError(file, key, f"unknown key; allowed: {', '.join(fields)}")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(hints[name], value, f"{prefix}.{name}" if prefix else name, file)
    missing = [
        n for n, f in fields.items()
        if n not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        key = f"{prefix}.{missing[0]}" if prefix else missing[0]
        raise ConfigError(file, key, "is required")
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if check is not None:
        for key, problem in check():  # key "" is a problem of the mapping as a whole
            raise ConfigError(file, f"{prefix}.{key}" if prefix and key else key or prefix, problem)
    return obj


def load_typed(cls: type[T], data: Any, file: str | Path | None = None, prefix: str = "") -> T:
    """Builds `cls` from parsed YAML data; raises ConfigError naming file and key."""
    return _load(cls, {} if data is None else data, prefix, str(file) if file else None)


def read_yaml(path: str | Path) -> Any:
    """Parses a YAML file strictly (strict_yaml); any unreadable or invalid file is a ConfigError."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, "", "file not found")
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_BYTES + 1)  # never read a huge file whole
    except OSError as err:
        raise ConfigError(path, "", f"cannot read: {err.strerror or err}") from None
    try:
        return parse_bytes(raw)
    except StrictYamlError as err:
        raise ConfigError(path, "", str(err)) from None



def load_file(cls: type[T], path: str | Path) -> T:
    return load_typed(cls, read_yaml(path), path)


def merge(base: Any, override: Any) -> Any:
    """Recursive mapping merge: keys of `override` replace those of `base`; lists replace whole."""
    if isinstance(base, dict) and isinstance(override, dict):
        out = dict(base)
        for k, v in override.items():
            out[k] = merge(base[k], v) if k in base else v
        return out
    return override


def set_override(data: dict, assignment: str, file: str | None = None) -> dict:
    """Applies one `--set a.b[2].c=value` (value parsed as YAML 1.2) to plain data, returning a copy.

    Mapping keys that do not exist yet are created (the typed load then rejects unknown ones);
    list indices must exist.
    """
    if "=" not in assignment:
        raise ConfigError(file, assignment, "--set expects key=value")
    key, raw = assignment.split("=", 1)
    key = key.strip()
    if not _SET_KEY.fullmatch(key):
        raise ConfigError(file, key, "--set key must look like name, a.b or a.b[2].c")
    try:
        value = parse_text(raw)
    except StrictYamlError as err:
        raise ConfigError(file, key, f"--set value {short_repr(raw)}: {err}") from None
    steps: list[str | int] = []
    for part in key.split("."):
        name, *indices = part.replace("]", "").split("[")
        steps += [name, *map(int, indices)]
    out = copy.deepcopy(data)
    node: Any = out
    for step, nxt in zip(steps[:-1], steps[1:], strict=True):
        node = _child(node, step, nxt, key, file)
    last = steps[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(file, key, f"no list entry {last}")
        node[last] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise ConfigError(file, key, "is not a mapping")
    return out


def _child(node: Any, step: str | int, nxt: str | int, key: str, file: str | None) -> Any:
    if isinstance(step, int):
        if not isinstance(node, list) or step >= len(node):
            raise ConfigError(file, key, f"no list entry {step}")
        return node[step]
    if not isinstance(node, dict):
        raise ConfigError(file, key, f"{step!r} is not inside a mapping")
    if node.get(step) is None:
        node[step] = [] if isinstance(nxt, int) else {}
    return node[step]
