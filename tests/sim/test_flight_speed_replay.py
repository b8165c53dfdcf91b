"""Replaying a flight record's velocity commands on the mock's multirotor model (issue 14: calibrating the mock on
the regime a follow flight flies), the fit that uses it, and ``calibrate-mock --measured --flight``."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from common.errors import UserError
from sim_helpers import BRIDGE_SCENARIO, flight
from sim_replay.flights.calibration import Measurement, fit_velocity_model, simulate_velocity_response
from sim_replay.flights.flight_speed_replay import read_flight, replay_on_model
from sim_replay.mock_autopilot.config import CALIBRATED_DYNAMICS
from sim_replay.synthetic.scenario import load_scenario


@pytest.fixture(scope="module")
def px4_mock_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The record of a 10 s follow flight on the mocked PX4 (a car accelerating to 6 m/s)."""
    d = tmp_path_factory.mktemp("px4_flight")
    scenario = d / "bridge.toml"
    scenario.write_text(BRIDGE_SCENARIO)
    flight(load_scenario(scenario), d, personality="px4", duration_s=10.0)
    return d / "record.jsonl"


def _measured(dynamics: dict) -> Measurement:
    """The calibration measurement of a vehicle flying ``dynamics`` (its drag seen as the cruise tilt)."""
    import math

    r = simulate_velocity_response(dynamics)
    tilt = math.degrees(math.atan(float(dynamics.get("drag_per_s", 0.0)) * r.steady_m_s / 9.80665))
    return Measurement(autopilot="px4", velocity_rise_s=r.rise_s, velocity_steady_m_s=r.steady_m_s,
                       cruise_tilt_deg=tilt, peak_tilt_deg=r.peak_tilt_deg, stop_time_s=r.stop_s,
                       peak_brake_tilt_deg=r.peak_brake_tilt_deg, ramp_lag_s=r.ramp_lag_s)


def test_a_flights_commands_replayed_on_the_model_that_flew_it_give_its_speeds(px4_mock_flight: Path) -> None:
    f = read_flight(px4_mock_flight)
    assert len(f.capture_s) == 150 and max(f.speed_m_s) > 5.0  # the vehicle did chase the car
    assert all(s > c for s, c in zip(f.sent_s, f.capture_s))  # each command went out after its frame
    own = replay_on_model(CALIBRATED_DYNAMICS["px4"], f)
    other = replay_on_model(CALIBRATED_DYNAMICS["ardupilot"], f)
    slow = replay_on_model({"velocity_time_constant_s": 2.0}, f)
    assert own.frames == 150
    assert own.rms_m_s < 0.15
    assert other.rms_m_s > 3 * own.rms_m_s and slow.rms_m_s > 3 * own.rms_m_s
    assert abs(own.bias_m_s) < 0.05


def test_the_fit_with_a_flight_picks_a_model_that_flies_it(px4_mock_flight: Path) -> None:
    dynamics = CALIBRATED_DYNAMICS["px4"]
    real = _measured(dynamics)
    f = read_flight(px4_mock_flight)
    fitted = fit_velocity_model(real, flights=[f])
    assert fitted is not None and fitted["velocity_model"] == "pi"
    replayed = replay_on_model({**fitted, "drag_per_s": dynamics["drag_per_s"]}, f)
    assert replayed.rms_m_s <= replay_on_model(dynamics, f).rms_m_s + 0.03


def test_a_record_without_the_fields_the_replay_needs_is_named(tmp_path: Path, px4_mock_flight: Path) -> None:
    lines = px4_mock_flight.read_text().splitlines()
    frames = [i for i, line in enumerate(lines) if json.loads(line).get("type") == "frame"]
    bad = json.loads(lines[frames[3]])
    del bad["truth"]["vehicle_speed_m_s"]
    lines[frames[3]] = json.dumps(bad)
    path = tmp_path / "record.jsonl"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"record\.jsonl, frame 3: no truth\.vehicle_speed_m_s"):
        read_flight(path)
    bad["truth"]["vehicle_speed_m_s"] = None  # a record may hold null (a value that was not finite)
    lines[frames[3]] = json.dumps(bad)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"frame 3: truth\.vehicle_speed_m_s is None, not a finite number"):
        read_flight(path)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", "calibrate-mock", *args], capture_output=True, text=True,
                          timeout=300, cwd=Path(__file__).resolve().parents[2])


def test_calibrate_mock_refits_a_saved_measurement_with_flights(tmp_path: Path, px4_mock_flight: Path) -> None:
    measured = tmp_path / "calibration.json"
    measured.write_text(json.dumps({"connect": "udpin:127.0.0.1:14540",
                                    "vehicle": _measured(CALIBRATED_DYNAMICS["px4"]).to_dict()}))
    out = tmp_path / "refit"
    done = _cli("--measured", str(measured), "--no-mock", "--flight", str(px4_mock_flight), "--out", str(out))
    assert done.returncode == 0, done.stderr
    result = json.loads((out / "calibration.json").read_text())
    assert result["suggested_keys"]["dynamics.velocity_model"] == "pi"
    (row,) = result["flights"]
    assert row["record"] == str(px4_mock_flight)
    assert row["suggested"]["rms_m_s"] <= row["calibrated"]["rms_m_s"] + 0.03
    assert "suggested model rms" in (out / "calibration.md").read_text()


@pytest.mark.parametrize("args, message", [
    ((), "give --connect URL"),
    (("--measured", "MISSING"), "--measured MISSING: cannot read"),
    (("--mock-only", "px4", "--flight", "x.jsonl"), "--flight fits the vehicle's model"),
    (("--connect", "udpin:127.0.0.1:14540", "--measured", "x.json"), "give one"),
])
def test_calibrate_mock_names_a_wrong_combination(tmp_path: Path, args: tuple, message: str) -> None:
    args = tuple(str(tmp_path / a) if a == "MISSING" else a for a in args)
    done = _cli(*args, "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert message.replace("MISSING", str(tmp_path / "MISSING")) in done.stderr
    assert "Traceback" not in done.stderr


def test_calibrate_mock_names_a_bad_measurement_field(tmp_path: Path) -> None:
    measured = tmp_path / "calibration.json"
    measured.write_text(json.dumps({"vehicle": {"autopilot": "px4", "velocity_rise_s": "slow"}}))
    done = _cli("--measured", str(measured), "--no-mock", "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert "field 'velocity_rise_s' is 'slow', of the wrong type" in done.stderr
