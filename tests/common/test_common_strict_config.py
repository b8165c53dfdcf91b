"""The one strict configuration loader (:mod:`common.strict_config`), shared by the control configuration,
scenarios, tuning spaces and objectives and training files: every problem names the file, the dotted key and
the value; nothing unknown is dropped and nothing wrong is defaulted."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import pytest

from common.errors import UserError
from common.strict_config import build_dataclass, raise_problems, read_config_file, show_value


class FileProblem(UserError):
    """The caller's own error class (each domain raises its own)."""


@dataclass
class Gains:
    kp: float = 1.0
    kd: float = 0.0


@dataclass
class Point:
    name: str
    xy: list[float]
    weight: Optional[float] = None


@dataclass
class Settings:
    points: list[Point]
    enabled: bool = True
    count: int = 3
    gains: Gains = field(default_factory=lambda: Gains(kp=2.5, kd=0.25))
    tags: list[str] = field(default_factory=list)


def build(data):
    problems: list[str] = []
    return build_dataclass(Settings, data, "", problems), problems


def test_a_valid_table_builds_with_conversions_and_defaults():
    s, problems = build({"points": [{"name": "a", "xy": [1, 2]}], "count": 4, "gains": {"kd": 1}})
    assert problems == []
    assert s.points == [Point("a", [1.0, 2.0])] and isinstance(s.points[0].xy[0], float)
    assert s.count == 4 and s.enabled is True
    # Keys left out of a nested table keep the field's own default instance (kp 2.5), not the class default (1.0).
    assert s.gains == Gains(kp=2.5, kd=1.0) and isinstance(s.gains.kd, float)


@pytest.mark.parametrize("data, problem", [
    ({"points": [], "gainz": {}}, "gainz: unknown key (did you mean 'gains'?)"),
    ({"points": [], "gains": {"kpp": 1}}, "gains.kpp: unknown key (did you mean 'gains.kp'?)"),
    ({"points": [], "zzz": 1}, "zzz: unknown key (known keys here: points, enabled, count, gains, tags)"),
    ({"points": [], "count": 2.5}, "count: 2.5 has the wrong type (expected an integer)"),
    ({"points": [], "count": True}, "count: true has the wrong type (expected an integer)"),
    ({"points": [], "enabled": 1}, "enabled: 1 has the wrong type (expected true or false)"),
    ({"points": [], "gains": {"kp": "high"}}, "gains.kp: 'high' has the wrong type (expected a number)"),
    ({"points": [], "gains": 3}, "gains: expected a table of keys, got 3"),
    ({"points": [], "tags": "a"}, "tags: 'a' has the wrong type (expected a list)"),
    ({"points": [{"name": "a", "xy": [1, "x"]}]}, "points[0].xy[1]: 'x' has the wrong type (expected a number)"),
    ({"points": [{"name": "a"}]}, "points[0].xy: required key missing"),
    ({}, "points: required key missing"),
    ([1, 2], "top level: expected a table of keys, got [1, 2]"),
])
def test_every_problem_names_the_key_and_the_value(data, problem):
    s, problems = build(data)
    assert problem in problems, problems


def test_a_wrong_value_is_never_kept_and_all_problems_are_reported_together():
    s, problems = build({"points": [], "count": "x", "enabled": 2, "gains": {"kp": None}})
    assert len(problems) == 3, problems
    assert s is not None and s.count == 3 and s.enabled is True and s.gains.kp == 2.5


def test_optional_takes_none_and_checks_anything_else():
    s, problems = build({"points": [{"name": "a", "xy": [0, 0], "weight": None}]})
    assert problems == [] and s.points[0].weight is None
    s, problems = build({"points": [{"name": "a", "xy": [0, 0], "weight": "w"}]})
    assert problems == ["points[0].weight: 'w' has the wrong type (expected a number)"]


def test_raise_problems_gives_one_line_per_problem_naming_the_source():
    raise_problems([], "f.toml", FileProblem)
    with pytest.raises(FileProblem) as e:
        raise_problems(["a: x", "b: y"], "f.toml", FileProblem)
    assert str(e.value) == "f.toml: a: x\nf.toml: b: y"


def test_read_config_file_names_the_file_in_every_failure(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(FileProblem, match=f"^{missing}: scenario file not found$"):
        read_config_file(missing, "scenario file", FileProblem)
    bad = tmp_path / "bad.toml"
    bad.write_text("[a\n")
    with pytest.raises(FileProblem, match=f"^{bad}: not valid TOML: "):
        read_config_file(bad, "scenario file", FileProblem)
    with pytest.raises(FileProblem, match="cannot read scenario file"):
        read_config_file(tmp_path, "scenario file", FileProblem)  # a folder
    good = tmp_path / "good.toml"
    good.write_text("[gains]\nkp = 1\n")
    assert read_config_file(good, "scenario file", FileProblem) == {"gains": {"kp": 1}}


def test_yaml_only_where_allowed(tmp_path):
    y = tmp_path / "c.yaml"
    y.write_text("gains: {kp: 1}\n")
    assert read_config_file(y, "configuration file", FileProblem, allow_yaml=True) == {"gains": {"kp": 1}}
    # Without allow_yaml every file is TOML (a scenario named .yaml is not silently read as YAML).
    with pytest.raises(FileProblem, match="not valid TOML"):
        read_config_file(y, "scenario file", FileProblem)
    empty = tmp_path / "e.yml"
    empty.write_text("")
    assert read_config_file(empty, "configuration file", FileProblem, allow_yaml=True) == {}
    bad = tmp_path / "c.yaml"
    bad.write_text("a: [1\n")
    with pytest.raises(FileProblem, match=f"^{bad}: not valid YAML: "):
        read_config_file(bad, "configuration file", FileProblem, allow_yaml=True)
    j = tmp_path / "c.json"
    j.write_text("{}")
    with pytest.raises(FileProblem, match=r"unsupported configuration file type '\.json' \(use \.toml, \.yaml or \.yml\)"):
        read_config_file(j, "configuration file", FileProblem, allow_yaml=True)


def test_show_value():
    assert [show_value(v) for v in (True, 2.5, 3, "a", {"x": 1}, [1, 2.0], None)] == \
        ["true", "2.5", "3", "'a'", "a table", "[1, 2]", "None"]
    assert show_value(list(range(40))) == "a list of 40 values"


def test_every_domain_loads_through_the_shared_loader(tmp_path):
    """Control configuration, scenario, search space and objective: the same file-level and key-level messages."""
    from control.config_io import load_config
    from control.errors import ConfigError
    from sim_replay.synthetic.scenario import ScenarioError, load_scenario
    from sim_replay.tuning.metrics import CLOSED_LOOP_METRICS
    from sim_replay.tuning.objective import ObjectiveError, load_objective
    from sim_replay.tuning.space import SpaceError, load_space

    missing = tmp_path / "missing.toml"
    for load, error, what in ((load_config, ConfigError, "configuration file"),
                              (load_scenario, ScenarioError, "scenario file"),
                              (load_space, SpaceError, "search space file"),
                              (lambda p: load_objective(p, CLOSED_LOOP_METRICS), ObjectiveError, "objective file")):
        with pytest.raises(error, match=f"^{missing}: {what} not found$"):
            load(missing)
    f = tmp_path / "typo.toml"
    f.write_text("[camera]\nwidth_pxx = 3\n")
    with pytest.raises(ScenarioError, match=r"camera\.width_pxx: unknown key \(did you mean 'camera\.width_px'\?\)"):
        load_scenario(f)
    f.write_text("[camera]\nhfov_deg = 'wide'\n")
    with pytest.raises(ConfigError, match=f"^{f}: camera.hfov_deg: 'wide' has the wrong type \\(expected a number\\)$"):
        load_config(f)
    f.write_text("[pruning]\npercentile = 'x'\n")
    with pytest.raises(ObjectiveError, match=r"pruning\.percentile: 'x' has the wrong type \(expected a number\)"):
        load_objective(f, CLOSED_LOOP_METRICS)


def test_the_link_configuration_loads_through_the_shared_loader():
    from app.mavlink.config import DEFAULT_STREAM_RATES_HZ, link_config_from_mapping
    from app.mavlink.errors import LinkConfigError

    with pytest.raises(LinkConfigError) as e:
        link_config_from_mapping({"urll": "udpin:0.0.0.0:14550", "gimbal": {"protocl": "v2"}, "baud": "fast"})
    assert str(e.value).splitlines() == [
        "mavlink config: urll: unknown key (did you mean 'url'?)",
        "mavlink config: gimbal.protocl: unknown key (did you mean 'gimbal.protocol'?)",
        "mavlink config: baud: 'fast' has the wrong type (expected an integer)"]
    cfg = link_config_from_mapping({"limits": {"max_up_speed_m_s": 2}, "stream_rates_hz": {"ATTITUDE": 5}})
    assert cfg.limits.max_up_speed_m_s == 2.0 and cfg.limits.max_horizontal_speed_m_s == 5.0
    assert cfg.stream_rates_hz == {**DEFAULT_STREAM_RATES_HZ, "ATTITUDE": 5}
