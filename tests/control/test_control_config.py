"""Configuration: TOML/YAML loading, rejection of unknown keys / bad values, printing, CLI, docs."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from app.cli import main
from control.config import ControlConfig
from control.config_docs import replace_table
from control.config_io import (check_key_value, config_from_dict, config_to_toml, iter_keys, load_config,
                               markdown_key_table)
from control.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DOCS = Path(__file__).resolve().parents[2] / "docs" / "control.md"


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_defaults_print_as_toml_that_loads_back_equal() -> None:
    text = config_to_toml(ControlConfig())
    assert config_from_dict(tomllib.loads(text)) == ControlConfig()
    plain = config_to_toml(ControlConfig(), annotate=False)
    assert "#" not in plain and config_from_dict(tomllib.loads(plain)) == ControlConfig()
    # every key appears with a comment giving its unit
    for info in iter_keys(ControlConfig()):
        assert f"\n{info.key.rsplit('.', 1)[1]} = " in text


def test_toml_and_yaml_files_load_and_partial_tables_keep_defaults(tmp_path: Path) -> None:
    toml_file = write(tmp_path, "f.toml", "[follow]\nmax_speed_m_s = 3\n[yaw.pid]\nkp = 2.0\n")
    yaml_file = write(tmp_path, "f.yaml", "follow:\n  max_speed_m_s: 3\nyaw:\n  pid:\n    kp: 2.0\n")
    for path in (toml_file, yaml_file):
        cfg = load_config(path)
        assert cfg.follow.max_speed_m_s == 3.0 and isinstance(cfg.follow.max_speed_m_s, float)
        assert cfg.yaw.pid.kp == 2.0
        assert cfg.yaw.pid.kd == ControlConfig().yaw.pid.kd  # the rest of [yaw.pid] keeps its default
        assert cfg.height == ControlConfig().height
    assert load_config(write(tmp_path, "empty.yml", "")) == ControlConfig()


@pytest.mark.parametrize("text,message", [
    ("[follow]\nmax_speed_m_s = -1\n", "f.toml: follow.max_speed_m_s: -1 is out of range (must be > 0 and <= 30)"),
    ("[follow]\nmax_sped_m_s = 2\n", "f.toml: follow.max_sped_m_s: unknown key (did you mean 'follow.max_speed_m_s'?)"),
    ("[folow]\nx = 1\n", "f.toml: folow: unknown key (did you mean 'follow'?)"),
    ("[limits]\nmin_height_m = \"low\"\n", "f.toml: limits.min_height_m: 'low' has the wrong type (expected a number)"),
    ("[yaw]\nenabled = 1\n", "f.toml: yaw.enabled: 1 has the wrong type (expected true or false)"),
    ("[state_machine]\nacquire_frames = 2.5\n", "state_machine.acquire_frames: 2.5 has the wrong type (expected an integer)"),
    ("[state_machine]\nacquire_frames = 0\n", "state_machine.acquire_frames: 0 is out of range (must be >= 1 and <= 1000)"),
    ("[follow]\nmax_speed_m_s = true\n", "follow.max_speed_m_s: true has the wrong type (expected a number)"),
    ("[follow]\ndistance_source = \"laser\"\n", "follow.distance_source: 'laser' is out of range (must be one of: box_size, ground_plane)"),
    ("[filter]\nmeasurement_std_px = nan\n", "filter.measurement_std_px: nan is out of range (must be > 0 and <= 1000)"),
    ("[limits]\nmax_horizontal_speed_m_s = 1e308\n",
     "f.toml: limits.max_horizontal_speed_m_s: 1e+308 is out of range (must be > 0 and <= 30)"),
    ("[limits]\nmax_distance_from_home_m = inf\n",
     "f.toml: limits.max_distance_from_home_m: inf is out of range (must be > 0 and <= 10000)"),
    ("[state_machine]\ncoast_timeout_s = -inf\n", "state_machine.coast_timeout_s: -inf is out of range (must be > 0 and <= 60)"),
    ("follow = 3\n", "f.toml: follow: expected a table of keys, got 3"),
    ("[limits]\nmin_height_m = 50\nmax_height_m = 40\n", "limits.min_height_m: 50 must be below limits.max_height_m (40)"),
    ("[state_machine]\ntrack_min_score = 0.8\n", "state_machine.track_min_score: 0.8 must not exceed state_machine.acquire_min_score (0.5)"),
    ("[follow]\nmax_speed_m_s = 9\n", "follow.max_speed_m_s: 9 exceeds limits.max_horizontal_speed_m_s (8)"),
    ("[height]\ndesired_height_m = 1\n", "height.desired_height_m: 1 is outside limits.min_height_m..limits.max_height_m (3..100)"),
])
def test_bad_values_are_rejected_naming_file_key_and_value(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(write(tmp_path, "f.toml", text))
    assert message in str(info.value)
    assert str(tmp_path / "f.toml") in str(info.value)


def test_several_problems_are_reported_together_and_file_errors_are_clear(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(write(tmp_path, "f.yaml", "follow:\n  max_speed_m_s: -1\n  nope: 1\n"))
    lines = str(info.value).splitlines()
    assert len(lines) == 2 and all(line.startswith(str(tmp_path / "f.yaml")) for line in lines)
    with pytest.raises(ConfigError, match="configuration file not found"):
        load_config(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="unsupported configuration file type '.json'"):
        load_config(write(tmp_path, "f.json", "{}"))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(write(tmp_path, "bad.toml", "[follow\n"))
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(write(tmp_path, "bad.yaml", "follow: [1\n"))
    with pytest.raises(ConfigError, match="top level: expected a table"):
        load_config(write(tmp_path, "list.yaml", "- 1\n"))


def test_in_memory_config_is_validated_by_the_follower() -> None:
    from control.follow import Follower
    cfg = ControlConfig()
    cfg.limits.max_yaw_rate_deg_s = -5.0
    with pytest.raises(ConfigError, match=r"limits.max_yaw_rate_deg_s: -5 is out of range \(must be > 0 and <= 360\)"):
        Follower(cfg)


def test_cli_config_defaults_prints_loadable_toml(capsys) -> None:
    assert main(["config", "--defaults"]) == 0
    out = capsys.readouterr().out
    assert config_from_dict(tomllib.loads(out)) == ControlConfig()
    assert "Unit: m/s" in out


def test_cli_config_check_valid_and_invalid(tmp_path: Path, capsys) -> None:
    good = write(tmp_path, "good.yaml", "follow:\n  desired_distance_m: 15\n")
    assert main(["config", "--check", str(good)]) == 0
    out = capsys.readouterr().out
    assert "configuration is valid" in out and "desired_distance_m = 15.0" in out and "[default: 10.0]" in out
    body = "\n".join(line for line in out.splitlines() if not line.startswith("#"))
    assert config_from_dict(tomllib.loads(body)).follow.desired_distance_m == 15.0

    bad = write(tmp_path, "bad.toml", "[follow]\nmax_speed_m_s = -1\n")
    assert main(["config", "--check", str(bad)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert f"sglafollow: error: {bad}: follow.max_speed_m_s: -1 is out of range (must be > 0 and <= 30)" in captured.err
    assert "Traceback" not in captured.err
    assert main(["config", "--check", str(tmp_path / "none.toml")]) == 2
    assert "configuration file not found" in capsys.readouterr().err


def test_docs_key_table_matches_the_dataclasses() -> None:
    text = DOCS.read_text(encoding="utf-8")
    for info in iter_keys(ControlConfig()):
        assert f"`{info.key}`" in text, f"docs/control.md does not mention {info.key}"
    assert replace_table(text) == text, "key table is stale: regenerate with python -m control.config_docs --write"
    assert markdown_key_table() in text


NUMERIC_KEYS = [info for info in iter_keys(ControlConfig()) if info.type in (int, float)]


def test_every_numeric_key_has_a_finite_range_that_holds_its_default() -> None:
    """Issue 15: e.g. limits.max_horizontal_speed_m_s = 1e308 was accepted (only a lower bound)."""
    for info in NUMERIC_KEYS:
        spec = info.spec
        low, high = (spec.gt if spec.gt is not None else spec.ge), (spec.lt if spec.lt is not None else spec.le)
        assert low is not None and high is not None, f"{info.key} has no {'lower' if low is None else 'upper'} bound"
        assert low < high and not spec.violates(info.value), info.key
        assert f"and {'<' if spec.lt is not None else '<='} {high:g}" in spec.range_text(), info.key


@pytest.mark.parametrize("key", [info.key for info in NUMERIC_KEYS])
def test_non_finite_and_huge_values_are_rejected_for_every_key(key: str) -> None:
    info = next(i for i in NUMERIC_KEYS if i.key == key)
    bad = [1e308, -1e308] + ([float("nan"), float("inf"), float("-inf")] if info.type is float else [2**62])
    for value in bad:
        problems = check_key_value(key, value)
        assert len(problems) == 1 and problems[0][0] == key, (key, value, problems)
        assert "out of range (must be " in problems[0][1] or "wrong type" in problems[0][1], problems
    assert check_key_value(key, info.value) == []


def test_shipped_configurations_and_tuning_spaces_fit_the_ranges() -> None:
    from sim_replay.tuning.space import load_space

    tuning = Path(__file__).resolve().parents[2] / "docs" / "tuning"
    files = sorted(tuning.glob("*.toml"))
    assert files, "docs/tuning/*.toml not found"
    for path in files:
        load_config(path)
    for offline in (False, True):
        for param in load_space(None, offline=offline).searched:
            info = next(i for i in NUMERIC_KEYS if i.key == param.key)
            assert not info.spec.violates(param.low) and not info.spec.violates(param.high), param.key
