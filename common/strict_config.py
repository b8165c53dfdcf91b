"""The one strict reader of configuration files into dataclasses.

Used for the control configuration (:mod:`control.config_io`), scenarios (:mod:`sim_replay.synthetic.scenario`),
tuning search spaces and objectives (:mod:`sim_replay.tuning`), training files (:mod:`sim_replay.training.config`)
and the link configuration read from a mapping (:func:`app.mavlink.config.link_config_from_mapping`):

- :func:`read_config_file` parses a TOML (or, where allowed, YAML) file into nested mappings; a missing,
  unreadable or unparsable file raises the caller's error class with a message naming the file.
- :func:`build_dataclass` builds a dataclass from those mappings and collects every problem as
  ``dotted.key: problem`` naming the value: unknown keys (with the closest known key, or the known keys),
  missing required keys, values of the wrong type. Nothing is silently dropped or defaulted.
- :func:`raise_problems` raises the caller's error class with one line ``<file>: <dotted.key>: <problem>`` per
  problem.

Supported field types: ``bool``, ``int``, ``float`` (an integer is accepted and converted), ``str``, nested
dataclasses (a table; keys left out keep the field's default instance's values), ``list[T]``, ``Optional[T]``
/ ``T | None``; any other annotation (``dict``, ``Any``) passes the value through for the caller to check.
Range checks are the caller's (each domain knows its own).
"""
from __future__ import annotations

import dataclasses
import difflib
import sys
import types
import typing
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import yaml

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 fallback
    import tomli as tomllib

#: Suffixes read as YAML where YAML is allowed (everything else is read as TOML).
YAML_SUFFIXES = (".yaml", ".yml")


def read_config_file(path: str | Path, what: str, error: Callable[[str], Exception], *,
                     allow_yaml: bool = False) -> Any:
    """The parsed content of the TOML file ``path`` (with ``allow_yaml``: ``.toml``, ``.yaml`` or ``.yml``, by
    suffix; other suffixes are refused). ``what`` names the file in messages ("scenario file"); ``error(message)``
    builds the exception raised for a file that is missing, unreadable or not valid TOML / YAML. An empty YAML
    file reads as an empty table."""
    path = Path(path)
    suffix = path.suffix.lower()
    if allow_yaml and suffix not in (".toml", *YAML_SUFFIXES):
        raise error(f"{path}: unsupported {what} type '{path.suffix}' (use .toml, .yaml or .yml)")
    as_yaml = allow_yaml and suffix in YAML_SUFFIXES
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read {what} ({exc})") from None
    try:
        data = yaml.safe_load(text) if as_yaml else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, yaml.YAMLError) as exc:
        detail = " ".join(str(exc).split())
        raise error(f"{path}: not valid {'YAML' if as_yaml else 'TOML'}: {detail}") from None
    return {} if data is None else data


def raise_problems(problems: Iterable[str], source: str, error: Callable[[str], Exception]) -> None:
    """Raise ``error`` with one line ``<source>: <problem>`` per problem; nothing when there is none."""
    lines = [f"{source}: {p}" for p in problems]
    if lines:
        raise error("\n".join(lines))


def build_dataclass(cls: type, data: Any, where: str, problems: list[str]) -> Any:
    """Dataclass ``cls`` built from the nested mappings ``data`` (parsed TOML / YAML) found at dotted key
    ``where`` ("" for the top level); every problem is appended to ``problems`` as ``dotted.key: problem``.
    Returns the instance, or None when it cannot be built (not a table, a required key missing or wrong)."""
    return _build(cls, None, data, where, problems)


def _build(cls: type, base: Any, data: Any, where: str, problems: list[str]) -> Any:
    """``cls`` from ``data``; keys left out take their values from ``base`` (an instance) or the field defaults."""
    if not isinstance(data, Mapping):
        problems.append(f"{where or 'top level'}: expected a table of keys, got {show_value(data)}")
        return None
    prefix = f"{where}." if where else ""
    before = len(problems)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            hint = difflib.get_close_matches(str(key), list(fields), n=1)
            extra = f" (did you mean '{prefix}{hint[0]}'?)" if hint else f" (known keys here: {', '.join(fields)})"
            problems.append(f"{prefix}{key}: unknown key{extra}")
            continue
        converted = _convert(value, hints[key], _default_instance(fields[key]), f"{prefix}{key}", problems)
        if converted is not _BAD:
            kwargs[key] = converted
    if base is None:
        for name, f in fields.items():
            if name not in data and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                problems.append(f"{prefix}{name}: required key missing")
    try:
        return cls(**kwargs) if base is None else dataclasses.replace(base, **kwargs)
    except TypeError as exc:  # a required key missing or of the wrong type: reported above
        if len(problems) == before:
            problems.append(f"{where or 'top level'}: {exc}")
        return None


_BAD = object()


def _default_instance(f: dataclasses.Field) -> Any:
    """The default value of a dataclass field (its factory called), or None when it has none."""
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None if f.default is dataclasses.MISSING else f.default


def _convert(value: Any, tp: Any, default: Any, key: str, problems: list[str]) -> Any:
    """``value`` checked against annotation ``tp`` (converted where needed), or ``_BAD`` with a problem added."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Union or isinstance(tp, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(value, inner[0], default, key, problems) if len(inner) == 1 else value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            problems.append(f"{key}: expected a table of keys, got {show_value(value)}")
            return _BAD
        base = default if dataclasses.is_dataclass(default) and not isinstance(default, type) else None
        built = _build(tp, base, value, key, problems)
        return _BAD if built is None else built
    if origin is list:
        if not isinstance(value, list):
            problems.append(f"{key}: {show_value(value)} has the wrong type (expected a list)")
            return _BAD
        items = [_convert(v, args[0] if args else Any, None, f"{key}[{i}]", problems) for i, v in enumerate(value)]
        return _BAD if any(i is _BAD for i in items) else items
    if tp in (bool, int, float, str):
        if not has_type(value, tp):
            problems.append(f"{key}: {show_value(value)} has the wrong type (expected {type_name(tp)})")
            return _BAD
        return float(value) if tp is float else value
    return value


def has_type(value: Any, tp: type) -> bool:
    """Whether ``value`` is a valid value of the scalar type ``tp`` (``bool``, ``int``, ``float``, ``str``): a
    bool is never a number and an integer is a valid ``float``."""
    if tp is bool:
        return isinstance(value, bool)
    if tp is str:
        return isinstance(value, str)
    return not isinstance(value, bool) and isinstance(value, int if tp is int else (int, float))


def type_name(tp: type) -> str:
    """How a message names the type a value should have: ``an integer``, ``a number``, ..."""
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(tp, str(tp))


def show_value(value: Any) -> str:
    """A value as a message shows it: ``true``, ``2.5``, ``'text'``, ``[1, 2]``; a table (and a long list) by
    its kind."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        text = "[" + ", ".join(show_value(v) for v in value) + "]"
        return text if len(text) <= 60 else f"a list of {len(value)} values"
    return repr(value)
