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
(key, problem) pairs for impossible values; they are raised with the key path prefixed.
"""

from __future__ import annotations

import copy
import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(Exception):
    """A configuration problem: which file, which key, what is wrong and what is allowed."""

    def __init__(self, file: str | Path | None, key: str, message: str):
        self.file, self.key, self.message = str(file) if file else "<input>", key, message
        super().__init__(f"{self.file}: {key or '<top>'}: {message}")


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
            raise ConfigError(file, key, f"{value!r} is not allowed; allowed: {', '.join(map(str, allowed))}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, list):
            raise ConfigError(file, key, f"must be a list, got {value!r}")
        (item_tp,) = typing.get_args(tp)[:1]
        return [_convert(item_tp, v, f"{key}[{i}]", file) for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(file, key, f"must be a mapping, got {value!r}")
        _, val_tp = typing.get_args(tp)
        return {str(k): _convert(val_tp, v, f"{key}.{k}", file) for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(file, key, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(file, key, f"must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(file, key, f"must be a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(file, key, f"must be a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"unsupported schema type {tp!r} at {key}")


def _load(cls: type[T], data: Any, prefix: str, file: str | None) -> T:
    if not isinstance(data, dict):
        raise ConfigError(file, prefix, f"must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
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
        for key, problem in check():
            raise ConfigError(file, f"{prefix}.{key}" if prefix else key, problem)
    return obj


def load_typed(cls: type[T], data: Any, file: str | Path | None = None, prefix: str = "") -> T:
    """Builds `cls` from parsed YAML data; raises ConfigError naming file and key."""
    return _load(cls, {} if data is None else data, prefix, str(file) if file else None)


def read_yaml(path: str | Path) -> Any:
    """Parses a YAML file; a missing file or a syntax error is a ConfigError."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, "", "file not found")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "syntax"
        raise ConfigError(path, "", f"invalid YAML ({where}): {getattr(err, 'problem', err)}") from None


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
    """Applies one `--set a.b[2].c=value` (value parsed as YAML) to plain data, returning a copy.

    Mapping keys that do not exist yet are created (the typed load then rejects unknown ones);
    list indices must exist.
    """
    if "=" not in assignment:
        raise ConfigError(file, assignment, "--set expects key=value")
    key, raw = assignment.split("=", 1)
    key = key.strip()
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ConfigError(file, key, f"--set value {raw!r} is not valid YAML") from None
    steps: list[str | int] = []
    for part in key.split("."):
        name, _, rest = part.partition("[")
        if name:
            steps.append(name)
        for index in filter(None, rest.replace("]", "").split("[")) if rest else []:
            if not index.isdigit():
                raise ConfigError(file, key, f"list index {index!r} is not a number")
            steps.append(int(index))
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
