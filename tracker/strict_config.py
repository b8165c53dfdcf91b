"""Strict construction of configuration dataclasses from parsed TOML/YAML: every unknown key, missing
required key and wrongly typed value is reported with its dotted key name (no silent defaults)."""
from __future__ import annotations

import dataclasses
import difflib
import sys
import typing
from pathlib import Path
from typing import Any, Callable

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 fallback
    import tomli as tomllib


def read_toml(path: Path, what: str, error: Callable[[str], Exception]) -> dict[str, Any]:
    """Parse a TOML file; ``error(message)`` builds the exception raised for a missing or invalid file."""
    if not path.is_file():
        raise error(f"{what} not found: {path}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{what} {path}: not valid TOML: {exc}") from None


def build_dataclass(cls: type, data: Any, where: str, errors: list[str]) -> Any:
    """Build dataclass ``cls`` from nested mappings (parsed TOML/YAML), appending every problem to ``errors``
    as ``dotted.key: problem`` (unknown keys with a suggestion, missing required keys, wrong types).
    Returns the instance, or None when it could not be constructed."""
    if not isinstance(data, dict):
        errors.append(f"{where or 'top level'}: expected a table, got {type(data).__name__}")
        return None
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            errors.append(f"{where}{'.' if where else ''}{key}: unknown key{hint}")
    kwargs = {}
    for name, f in fields.items():
        key = f"{where}{'.' if where else ''}{name}"
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:  # type: ignore[misc]
                errors.append(f"{key}: required key missing")
            continue
        kwargs[name] = _convert(data[name], hints[name], key, errors)
    try:
        return cls(**kwargs)
    except TypeError:
        return None


def _convert(value: Any, tp: Any, key: str, errors: list[str]) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Union:
        if value is None:
            return None
        return _convert(value, next(a for a in args if a is not type(None)), key, errors)
    if dataclasses.is_dataclass(tp):
        return build_dataclass(tp, value, key, errors)
    if origin is list:
        if not isinstance(value, list):
            errors.append(f"{key}: expected a list, got {value!r}")
            return []
        return [_convert(v, args[0], f"{key}[{i}]", errors) for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            errors.append(f"{key}: expected true/false, got {value!r}")
        return value
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (tp is int and not isinstance(value, int)):
            errors.append(f"{key}: expected {'an integer' if tp is int else 'a number'}, got {value!r}")
            return value
        return tp(value)
    if tp is str:
        if not isinstance(value, str):
            errors.append(f"{key}: expected a string, got {value!r}")
        return value
    return value
