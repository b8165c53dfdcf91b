"""The search space of ``sglafollow tune``: which control-configuration keys a study searches, and over what.

A space file (TOML) has one table per key, named by the key's dotted control-configuration name (the names
``sglafollow config --defaults`` prints; units are the key's own, e.g. degrees in ``*_deg`` keys)::

    [yaw.pid.kp]                     # a number key: a range
    low = 0.3
    high = 4.0
    log = true                       # sample on a log scale (needs low > 0)

    [state_machine.acquire_frames]   # an integer key: an integer range, optional step
    low = 2
    high = 10
    step = 2

    [gimbal.mode]                    # a choice among values (strings, true/false or numbers)
    choices = ["rate", "angle"]

    [yaw.pid.ki]                     # a fixed value: not searched, set in every trial
    fixed = 0.0

Each value is checked by the configuration's own rules (:func:`control.config_io.check_key_value`): an
unknown key gets a suggestion, a value outside the key's allowed range or of the wrong type is an error, so
every configuration a study can produce loads in ``sglafollow run`` / ``replay``. Problems raise
:class:`SpaceError` naming the file, the key and the value.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

from common.errors import UserError
from control.config import ControlConfig
from control.config_io import check_key_value, config_from_dict, config_to_dict, iter_keys
from common.strict_config import raise_problems, read_config_file, show_value as _show

#: The fields of one parameter table.
SPEC_FIELDS = ("low", "high", "log", "step", "choices", "fixed")

#: Keys each scenario sets for its flight (:func:`sim_replay.flights.closed_loop.control_for_scenario`): tuning them
#: in closed loop would change nothing.
SCENARIO_KEYS = ("follow.desired_distance_m", "height.desired_height_m", "camera.hfov_deg", "camera.vfov_deg")

BUILTIN_DIR = Path(__file__).parent
DEFAULT_SPACE = BUILTIN_DIR / "default_space.toml"
DEFAULT_OFFLINE_SPACE = BUILTIN_DIR / "default_offline_space.toml"


class SpaceError(UserError, ValueError):
    """A search-space file is invalid; the message names the file, the key and the value (a user error:
    the command line prints it and exits 2)."""


@dataclass(frozen=True)
class Param:
    """One key of the space.

    Attributes:
        key: dotted control-configuration key (its unit is the key's, see ``sglafollow config --defaults``).
        kind: ``float`` or ``int`` (a range), ``categorical`` (``choices``) or ``fixed`` (one value, not searched).
        low, high: range bounds, inclusive (float/int).
        log: sample the range on a log scale.
        step: discretisation step of the range (None: continuous float / step 1 int).
        choices: the values of a categorical parameter.
        fixed: the value of a fixed parameter.
    """

    key: str
    kind: str
    low: Optional[float] = None
    high: Optional[float] = None
    log: bool = False
    step: Optional[float] = None
    choices: tuple[Any, ...] = ()
    fixed: Any = None

    @property
    def searched(self) -> bool:
        return self.kind != "fixed"

    def suggest(self, trial: Any) -> Any:
        """Draw the value from an Optuna trial (``trial.suggest_*`` named by the dotted key)."""
        if self.kind == "float":
            return trial.suggest_float(self.key, self.low, self.high, log=self.log, step=self.step)
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high), step=int(self.step or 1), log=self.log)
        if self.kind == "categorical":
            return trial.suggest_categorical(self.key, list(self.choices))
        raise ValueError(f"{self.key}: a fixed parameter is not suggested")

    def contains(self, value: Any) -> bool:
        """Whether the study could draw ``value`` for this key."""
        if self.kind == "categorical":
            return any(type(value) is type(c) and value == c for c in self.choices)
        if self.kind == "fixed":
            return value == self.fixed
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if not self.low <= value <= self.high:
            return False
        if self.step is not None and not self.log:
            k = (value - self.low) / self.step
            return abs(k - round(k)) < 1e-9
        return True

    def describe(self) -> str:
        """Short text, e.g. ``0.3..4 (log)``, ``one of rate, angle``, ``fixed 0``."""
        if self.kind == "fixed":
            return f"fixed {_show(self.fixed)}"
        if self.kind == "categorical":
            return "one of " + ", ".join(_show(c) for c in self.choices)
        extra = " (log)" if self.log else (f" step {_show(self.step)}" if self.step is not None else "")
        return f"{_show(self.low)}..{_show(self.high)}{extra}"


@dataclass(frozen=True)
class SearchSpace:
    """The parameters of a study, in file order; ``source`` is the file they came from."""

    params: tuple[Param, ...]
    source: str

    @property
    def searched(self) -> tuple[Param, ...]:
        return tuple(p for p in self.params if p.searched)

    def fixed_values(self) -> dict[str, Any]:
        """Dotted key -> value of the fixed parameters."""
        return {p.key: p.fixed for p in self.params if not p.searched}

    def suggest(self, trial: Any) -> dict[str, Any]:
        """Dotted key -> value drawn for every searched parameter."""
        return {p.key: p.suggest(trial) for p in self.searched}

    def outside(self, values: Mapping[str, Any]) -> list[str]:
        """``key = value (range)`` for each searched key whose value in ``values`` the space cannot draw."""
        return [f"{p.key} = {_show(values[p.key])} (space: {p.describe()})"
                for p in self.searched if not p.contains(values[p.key])]

    def to_dict(self) -> dict[str, str]:
        """Key -> description (for the study's record of its settings)."""
        return {p.key: p.describe() for p in self.params}


def load_space(path: Optional[str | Path], *, offline: bool = False) -> SearchSpace:
    """Read a space file (``None``: the built-in default space, closed-loop or offline)."""
    p = Path(path) if path is not None else (DEFAULT_OFFLINE_SPACE if offline else DEFAULT_SPACE)
    data = read_config_file(p, "search space file", SpaceError)
    return space_from_dict(data, str(p), offline=offline)


def space_from_dict(data: Mapping[str, Any], source: str, *, offline: bool = False) -> SearchSpace:
    """Build and check a :class:`SearchSpace` from parsed TOML; every problem is reported together.

    ``offline``: the space of ``tune --records`` (open loop), which may only hold ``filter.*`` and
    ``state_machine.*`` keys (the recorded camera did not move with the gains, so no other key can be judged).
    """
    errors: list[str] = []
    params: list[Param] = []
    for key, spec in _leaf_tables(data, ""):
        param = _param(key, spec, errors)
        if param is None:
            continue
        if not offline and key in SCENARIO_KEYS:
            errors.append(f"{key}: is set by each scenario for its flight (follow distance, height and camera "
                          "come from the scenario file), so tuning it changes nothing; remove it")
            continue
        if offline and not key.startswith(("filter.", "state_machine.")):
            errors.append(f"{key}: offline tuning (--records) can only tune filter.* and state_machine.* keys "
                          "(the recorded camera did not move with other gains, so their effect cannot be judged)")
            continue
        params.append(param)
    if not errors and not any(p.searched for p in params):
        errors.append("no parameter to search (every key is fixed or the file is empty)")
    raise_problems(errors, source, SpaceError)
    return SearchSpace(tuple(params), source)


def _leaf_tables(data: Mapping[str, Any], prefix: str) -> Iterable[tuple[str, Any]]:
    """``(dotted key, table)`` of each parameter table. A table all of whose values are tables is a level of
    key names (``[yaw.pid.kp]`` nests ``kp`` in ``pid`` in ``yaw``); any other value is a parameter table."""
    for name, value in data.items():
        key = f"{prefix}{name}"
        if isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values()):
            yield from _leaf_tables(value, key + ".")
        else:
            yield key, value


def _param(key: str, spec: Any, errors: list[str]) -> Optional[Param]:
    """The checked :class:`Param` of one table, or None (problems appended to ``errors``)."""
    info = _KEYS.get(key)
    inside = [k for k in _KEYS if k.startswith(key + ".")]
    if info is None and inside:
        errors.append(f"{key}: is a table of keys, not a key; name one of its keys ({', '.join(inside[:4])}"
                      f"{', ...' if len(inside) > 4 else ''})")
        return None
    if info is None:
        # The configuration's own check names the unknown part of the key and suggests a known one.
        errors.extend(f"{name}: {problem}" for name, problem in check_key_value(key, 0.0))
        return None
    if not isinstance(spec, dict):
        errors.append(f"{key}: expected a table with low/high, choices or fixed, got {_show(spec)}")
        return None
    before = len(errors)
    for field in spec:
        if field not in SPEC_FIELDS:
            hint = difflib.get_close_matches(field, SPEC_FIELDS, n=1)
            errors.append(f"{key}: unknown field '{field}'" + (f" (did you mean '{hint[0]}'?)" if hint else "")
                          + f"; a parameter table has: {', '.join(SPEC_FIELDS)}")
    given = [f for f in ("low", "choices", "fixed") if f in spec]
    if "high" in spec and "low" not in spec:
        given.append("high")
    if len(given) != 1:
        errors.append(f"{key}: give exactly one of low/high (a range), choices or fixed; got "
                      f"{', '.join(given) if given else 'none of them'}")
    if len(errors) > before:
        return None
    ktype = info.type
    if "fixed" in spec:
        return _fixed(key, spec, errors)
    if "choices" in spec:
        return _categorical(key, spec, errors)
    if ktype in (bool, str):
        errors.append(f"{key}: a {'true/false' if ktype is bool else 'text'} key takes choices = [...] or fixed, "
                      f"not a range (allowed: {_allowed(info)})")
        return None
    return _range(key, spec, ktype, errors)


def _check_value(key: str, field: str, value: Any, errors: list[str]) -> bool:
    """Check one value the study may set for ``key`` with the configuration's rules; False if invalid."""
    problems = check_key_value(key, value)
    # The configuration's problem text starts with the value ("-1 is out of range (must be >= 0)").
    errors.extend(f"{key}: {field} = {problem}" if name == key else f"{name}: {problem}" for name, problem in problems)
    return not problems


def _only(key: str, spec: dict[str, Any], field: str, errors: list[str]) -> bool:
    """A fixed or choice parameter has that one field; False (and an error) when it has others."""
    extra = [f for f in spec if f != field]
    if extra:
        errors.append(f"{key}: a parameter with '{field}' has no other field, got {', '.join(extra)}")
    return not extra


def _fixed(key: str, spec: dict[str, Any], errors: list[str]) -> Optional[Param]:
    if not _only(key, spec, "fixed", errors):
        return None
    value = spec["fixed"]
    if not _check_value(key, "fixed", value, errors):
        return None
    return Param(key, "fixed", fixed=float(value) if _KEYS[key].type is float else value)


def _categorical(key: str, spec: dict[str, Any], errors: list[str]) -> Optional[Param]:
    if not _only(key, spec, "choices", errors):
        return None
    choices = spec["choices"]
    if not isinstance(choices, list) or not choices:
        errors.append(f"{key}: choices must be a non-empty list, got {_show(choices)}")
        return None
    ok = all([_check_value(key, "choices", c, errors) for c in choices])
    if not ok:
        return None
    if _KEYS[key].type is float:
        choices = [float(c) for c in choices]
    if len(set(map(repr, choices))) != len(choices):
        errors.append(f"{key}: choices repeat a value: {', '.join(_show(c) for c in choices)}")
        return None
    return Param(key, "categorical", choices=tuple(choices))


def _range(key: str, spec: dict[str, Any], ktype: type, errors: list[str]) -> Optional[Param]:
    before = len(errors)
    if "high" not in spec:
        errors.append(f"{key}: a range needs both low and high (high is missing)")
        return None
    low, high = spec["low"], spec["high"]
    log = spec.get("log", False)
    step = spec.get("step")
    if not isinstance(log, bool):
        errors.append(f"{key}: log = {_show(log)}: expected true or false")
    if step is not None and (isinstance(step, bool) or not isinstance(step, (int, float))
                             or (ktype is int and not isinstance(step, int)) or not step > 0):
        errors.append(f"{key}: step = {_show(step)}: expected a positive {'integer' if ktype is int else 'number'}")
    if not (_check_value(key, "low", low, errors) and _check_value(key, "high", high, errors)):
        return None
    if len(errors) > before:
        return None
    if not low < high:
        errors.append(f"{key}: low = {_show(low)} must be below high = {_show(high)} (for one value use fixed)")
        return None
    if log is True and not low > 0:
        errors.append(f"{key}: log = true needs low > 0, got low = {_show(low)}")
        return None
    if log is True and step is not None:
        errors.append(f"{key}: step cannot be combined with log = true")
        return None
    if ktype is float:
        low, high = float(low), float(high)
        step = None if step is None else float(step)
    return Param(key, "float" if ktype is float else "int", low=low, high=high, log=log, step=step)


def _allowed(info: Any) -> str:
    return "true or false" if info.type is bool else info.spec.range_text()


_KEYS = {info.key: info for info in iter_keys(ControlConfig())}


def apply_values(base: ControlConfig, values: Mapping[str, Any], source: str) -> ControlConfig:
    """``base`` with the dotted keys of ``values`` set, validated with every cross-key rule of the configuration.

    Raises :class:`control.errors.ConfigError` (``source`` names where the values came from, e.g. ``trial 7``)
    when the combination is invalid, e.g. a ``state_machine.track_min_score`` above ``acquire_min_score``.
    """
    data = config_to_dict(base)
    for key, value in values.items():
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node[part]
        node[parts[-1]] = value
    return config_from_dict(data, source)


def values_of(cfg: ControlConfig, keys: Iterable[str]) -> dict[str, Any]:
    """Dotted key -> value of ``cfg`` for ``keys``."""
    flat = {info.key: info.value for info in iter_keys(cfg)}
    return {k: flat[k] for k in keys}
