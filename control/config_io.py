"""Load, validate and print :class:`control.config.ControlConfig` (TOML or YAML).

- :func:`load_config` reads a ``.toml`` / ``.yaml`` / ``.yml`` file with the project's one strict loader
  (:mod:`common.strict_config`: unknown keys, wrong types) and adds the ranges and cross-key rules of the
  control keys; every problem is reported in one :class:`ConfigError` whose lines read
  ``<file>: <dotted.key>: <problem>``.
- :func:`config_to_toml` writes a configuration as TOML (values via ``tomli_w``) with a comment per key
  giving unit, range and meaning; the output loads back to an equal configuration.
- :func:`markdown_key_table` renders the key reference used in ``docs/control.md``.
"""
from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

import tomli_w

from common.strict_config import (build_dataclass, has_type, raise_problems, read_config_file, show_value as _show,
                                   type_name)
from control.config import ControlConfig
from control.errors import ConfigError
from control.params import ParamSpec


@dataclass(frozen=True)
class KeyInfo:
    """One leaf key of a configuration: dotted name, Python type, spec, value and resolved unit."""

    key: str
    type: type
    spec: ParamSpec
    value: Any
    unit: str


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _sections(cls: type) -> Iterator[tuple[dataclasses.Field, type]]:
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        yield f, hints[f.name]


def iter_keys(cfg: Any, prefix: str = "", units: Mapping[str, str] | None = None) -> Iterator[KeyInfo]:
    """Every leaf key of a config dataclass instance, depth first, in declaration order."""
    for f, ftype in _sections(type(cfg)):
        value = getattr(cfg, f.name)
        name = prefix + f.name
        if "section" in f.metadata:
            yield from iter_keys(value, name + ".", f.metadata.get("units") or units)
            continue
        spec: ParamSpec = f.metadata["param"]
        unit = spec.unit.format(**units) if units else spec.unit
        yield KeyInfo(name, ftype, spec, value, unit)


# --------------------------------------------------------------------------------------------- load


def load_config(path: str | Path) -> ControlConfig:
    """Read and validate a configuration file (``.toml``, ``.yaml`` or ``.yml``).

    Keys left out keep their defaults. Raises :class:`ConfigError` naming the file for a missing or
    unreadable file, a syntax error, or any invalid key or value.
    """
    data = read_config_file(path, "configuration file", ConfigError, allow_yaml=True)
    return config_from_dict(data, source=str(path))


def config_from_dict(data: Any, source: str = "<config>") -> ControlConfig:
    """Build a validated :class:`ControlConfig` from nested mappings (as parsed from TOML/YAML)."""
    errors: list[str] = []
    cfg = build_dataclass(ControlConfig, data, "", errors) or ControlConfig()
    errors.extend(_check_values(cfg, cross_checks=not errors))
    raise_problems(errors, source, ConfigError)
    return cfg


def validate_config(cfg: ControlConfig, source: str = "<config>") -> ControlConfig:
    """Check types, ranges and cross-key rules of an in-memory configuration; returns it unchanged."""
    raise_problems(_check_values(cfg), source, ConfigError)
    return cfg


def check_key_value(key: str, value: Any) -> list[tuple[str, str]]:
    """Problems of setting the dotted leaf ``key`` to ``value`` (every other key at its default), found by the
    same checks as :func:`config_from_dict`: an unknown key (with a suggestion), a table named instead of a
    key, a wrong type, an out-of-range value. Cross-key rules are not checked. Returns ``(dotted name at
    fault, problem)`` pairs, e.g. ``("yaw.pid.kpp", "unknown key (did you mean 'yaw.pid.kp'?)")`` or
    ``("yaw.pid.kp", "-1 is out of range (must be >= 0)")``; empty when ``value`` is valid for ``key``."""
    data: dict[str, Any] = {}
    node = data
    parts = key.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    errors: list[str] = []
    cfg = build_dataclass(ControlConfig, data, "", errors)
    if not errors:
        errors.extend(_check_values(cfg, cross_checks=False))
    return [tuple(e.split(": ", 1)) for e in errors]  # type: ignore[misc]


def _check_values(cfg: ControlConfig, cross_checks: bool = True) -> list[str]:
    errors = []
    for info in iter_keys(cfg):
        if not has_type(info.value, info.type):
            errors.append(f"{info.key}: {_show(info.value)} has the wrong type (expected {type_name(info.type)})")
        elif info.type is not bool and info.spec.violates(info.value):
            errors.append(f"{info.key}: {_show(info.value)} is out of range (must be {info.spec.range_text()})")
    if errors or not cross_checks:
        return errors
    lim, sm = cfg.limits, cfg.state_machine
    pairs = [
        ("limits.min_height_m", lim.min_height_m, "limits.max_height_m", lim.max_height_m),
        ("limits.gimbal_pitch_min_deg", lim.gimbal_pitch_min_deg, "limits.gimbal_pitch_max_deg", lim.gimbal_pitch_max_deg),
        ("limits.gimbal_yaw_min_deg", lim.gimbal_yaw_min_deg, "limits.gimbal_yaw_max_deg", lim.gimbal_yaw_max_deg),
    ]
    for lo_key, lo, hi_key, hi in pairs:
        if not lo < hi:
            errors.append(f"{lo_key}: {_show(lo)} must be below {hi_key} ({_show(hi)})")
    if sm.track_min_score > sm.acquire_min_score:
        errors.append(
            f"state_machine.track_min_score: {_show(sm.track_min_score)} must not exceed "
            f"state_machine.acquire_min_score ({_show(sm.acquire_min_score)})"
        )
    if cfg.height.enabled and not lim.min_height_m <= cfg.height.desired_height_m <= lim.max_height_m:
        errors.append(
            f"height.desired_height_m: {_show(cfg.height.desired_height_m)} is outside "
            f"limits.min_height_m..limits.max_height_m ({_show(lim.min_height_m)}..{_show(lim.max_height_m)})"
        )
    if cfg.follow.max_speed_m_s > lim.max_horizontal_speed_m_s:
        errors.append(
            f"follow.max_speed_m_s: {_show(cfg.follow.max_speed_m_s)} exceeds "
            f"limits.max_horizontal_speed_m_s ({_show(lim.max_horizontal_speed_m_s)})"
        )
    return errors


# --------------------------------------------------------------------------------------------- print


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Nested plain dict of a config dataclass (tables as dicts)."""
    return dataclasses.asdict(cfg)


def config_to_toml(cfg: ControlConfig, *, annotate: bool = True) -> str:
    """TOML text of ``cfg``; with ``annotate`` each key gets a comment (unit, range, meaning) and keys that
    differ from the defaults say so. The text loads back (:func:`config_from_dict`) to an equal config."""
    defaults = {info.key: info.value for info in iter_keys(ControlConfig())}
    lines: list[str] = []
    _emit_table(cfg, "", None, lines, defaults, annotate)
    return "\n".join(lines).strip() + "\n"


def _emit_table(obj: Any, prefix: str, units: Mapping[str, str] | None, lines: list[str],
                defaults: Mapping[str, Any], annotate: bool) -> None:
    nested = []
    for f, _ in _sections(type(obj)):
        value = getattr(obj, f.name)
        key = prefix + f.name
        if "section" in f.metadata:
            nested.append((f, value, key))
            continue
        spec: ParamSpec = f.metadata["param"]
        if annotate:
            unit = spec.unit.format(**units) if units else spec.unit
            note = "" if defaults.get(key) == value else f" [default: {tomli_w.dumps({'x': defaults[key]})[4:].strip()}]"
            lines.append(f"# {spec.doc} Unit: {unit}. Allowed: {_allowed(spec, type(value))}.{note}")
        lines.append(tomli_w.dumps({f.name: value}).strip())
    for f, value, key in nested:
        lines.append("")
        if annotate:
            lines.append(f"# {f.metadata['section']}")
        lines.append(f"[{key}]")
        _emit_table(value, key + ".", f.metadata.get("units") or units, lines, defaults, annotate)


def _allowed(spec: ParamSpec, ftype: type) -> str:
    return "true or false" if ftype is bool else spec.range_text()


def markdown_key_table(cfg: ControlConfig | None = None) -> str:
    """A Markdown table of every key: key, unit, default, allowed range, meaning."""
    cfg = cfg or ControlConfig()
    rows = ["| key | unit | default | allowed | meaning |", "| --- | --- | --- | --- | --- |"]
    for info in iter_keys(cfg):
        default = tomli_w.dumps({"x": info.value})[4:].strip()
        rows.append(
            f"| `{info.key}` | {info.unit} | `{default}` | {_allowed(info.spec, info.type)} | {info.spec.doc} |"
        )
    return "\n".join(rows) + "\n"
