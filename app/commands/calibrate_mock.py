"""``sglafollow calibrate-mock``: fly the same command sequence on a real autopilot (a SITL) and on the mocked
autopilot of the same kind, and print how their responses compare.

    sglafollow calibrate-mock --connect tcp:127.0.0.1:5760 --out results/calibration/ardupilot
    sglafollow calibrate-mock --connect udpin:127.0.0.1:14540 --out results/calibration/px4

SIMULATION ONLY: it arms the vehicle behind --connect and takes off (a SITL standing on the ground, ready to
arm). The sequence (take-off, forward velocity and yaw-rate steps, a gimbal step when there is a gimbal,
setpoint loss at speed, a refused take-off while disarmed) is :mod:`sim_replay.flights.calibration`. The mock is flown
with the same gimbal presence as the vehicle. Writes ``calibration.json`` (both measurements, the comparison and
the mock / framing keys that reproduce the real vehicle) and ``calibration.md`` (the table) to ``--out``.

``--flight RECORD`` (repeatable) adds follow flights of the same vehicle (``sglafollow replay --connect ... --out
DIR`` writes ``DIR/record.jsonl``): their velocity commands are replayed on each velocity model the fit tries, and of
the models that agree with the step measurements, the one whose speeds stay closest to the flown ones is suggested
(:mod:`sim_replay.flights.flight_speed_replay`). ``--measured FILE`` takes the vehicle's measurement from a
``calibration.json`` written before instead of flying it again:

    sglafollow calibrate-mock --measured results/calibration/px4/calibration.json --no-mock \
        --flight results/px4_speed_changes/record.jsonl --out results/calibration/px4_refit
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from app.commands.number_options import add_target_system_option, check_target_system


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate-mock", help="compare the mocked autopilot with a SITL on one command sequence",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", metavar="URL",
                   help="pymavlink URL of the SITL (ArduPilot: tcp:127.0.0.1:5760; PX4: udpin:127.0.0.1:14540)")
    p.add_argument("--measured", metavar="FILE",
                   help="calibration.json of an earlier run: use its vehicle measurement instead of flying one")
    p.add_argument("--flight", metavar="RECORD", action="append", default=[],
                   help="flight record of the same vehicle whose commands the velocity fit replays (repeatable)")
    add_target_system_option(p)
    p.add_argument("--out", metavar="DIR", default="results/calibration", help="output folder")
    p.add_argument("--no-mock", action="store_true", help="measure only the vehicle behind --connect")
    p.add_argument("--mock-only", metavar="PERSONALITY", choices=("ardupilot", "px4"),
                   help="measure only the mock of this personality (no --connect vehicle is flown)")
    p.set_defaults(func=run)


def link_config(url: str, target_system: int):
    """The calibration's link: the replay's telemetry rates, and no brake on a missing setpoint (the loss step
    measures what the autopilot does on its own)."""
    from app.commands.control_options import simulation_base_config
    from app.link_setup import link_config_for
    from sim_replay.flights.closed_loop import REPLAY_STREAM_RATES_HZ

    return link_config_for(url, simulation_base_config(None), stream_rates_hz=dict(REPLAY_STREAM_RATES_HZ),
                           setpoint_timeout_s=120.0, discovery_timeout_s=30.0, link_timeout_s=3.0,
                           target_system=target_system)


def _measure(link, label: str, url: str):
    from app.mavlink.errors import LinkError
    from common.errors import UserError
    from sim_replay.flights.calibration import measure

    try:
        return measure(link, log=lambda s: print(f"  {label}: {s}", file=sys.stderr, flush=True))
    except LinkError as exc:
        raise UserError(f"calibration on {label} ({url}) failed: {exc}") from None


def _measure_vehicle(url: str, target_system: int):
    """The measurement of the vehicle at ``url`` and whether it has a gimbal."""
    from app.mavlink.errors import LinkError
    from app.mavlink.link import AutopilotLink
    from common.errors import UserError

    try:
        link = AutopilotLink.connect(url, link_config(url, target_system))
    except LinkError as exc:
        raise UserError(f"cannot connect to the vehicle at {url}: {exc}") from None
    try:
        return _measure(link, "vehicle", url), link.gimbal.present
    finally:
        link.close()


def _measure_mock(personality: str, gimbal: bool):
    """The measurement of the mock of ``personality`` (calibrated dynamics), with or without a gimbal."""
    from sim_replay.flights.loopback import loopback_vehicle
    from sim_replay.mock_autopilot import GimbalModelConfig, MockConfig

    config = MockConfig(personality=personality, speedup=1.0, gimbal=GimbalModelConfig(protocol="v2" if gimbal else "none"))
    with loopback_vehicle(config, lambda url: link_config(url, 1)) as (_, link):
        return _measure(link, f"mock {personality}", "loopback")


def _read_measured(path: str):
    """The vehicle measurement and gimbal presence in the ``calibration.json`` at ``path``."""
    from common.errors import UserError
    from sim_replay.flights.calibration import Measurement

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise UserError(f"--measured {path}: cannot read ({exc.strerror})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"--measured {path}: not a JSON file ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("vehicle"), dict):
        raise UserError(f"--measured {path}: no 'vehicle' measurement (write one with calibrate-mock --connect)")
    try:
        real = Measurement.from_dict(data["vehicle"], f"--measured {path}, vehicle")
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if real.autopilot not in ("ardupilot", "px4"):
        raise UserError(f"--measured {path}, vehicle: autopilot {real.autopilot!r}, expected ardupilot or px4")
    return real, real.gimbal_step_s is not None


def _flight_rows(flights, personality: str, suggested: dict) -> list[dict]:
    """Per flight: how the suggested velocity model and the mock's calibrated one replay its commands."""
    from sim_replay.flights.flight_speed_replay import replay_on_model
    from sim_replay.mock_autopilot.config import CALIBRATED_DYNAMICS

    fitted = {k.split(".", 1)[1]: v for k, v in suggested.items() if k.startswith("dynamics.")}
    fitted.pop("yaw_rate_time_constant_s", None)
    rows = []
    for flight in flights:
        row = {"record": str(flight.path)}
        for name, dyn in (("suggested", fitted), ("calibrated", CALIBRATED_DYNAMICS[personality])):
            r = replay_on_model(dyn, flight)
            row[name] = {"rms_m_s": round(r.rms_m_s, 3), "bias_m_s": round(r.bias_m_s, 3)}
        rows.append(row)
    return rows


def run(args: argparse.Namespace) -> int:
    from app.output_paths import check_output_dir
    from common.errors import UserError
    from sim_replay.flights.calibration import compare, format_table, mock_dynamics_from
    from sim_replay.flights.flight_speed_replay import read_flight

    if not (args.connect or args.measured or args.mock_only):
        raise UserError("calibrate-mock: give --connect URL (a SITL to fly), --measured FILE or --mock-only PERSONALITY")
    if args.connect and args.measured:
        raise UserError("calibrate-mock: --connect and --measured both give the vehicle's measurement; give one")
    if args.flight and args.mock_only:
        raise UserError("calibrate-mock: --flight fits the vehicle's model; it needs --connect or --measured, "
                        "not --mock-only")
    out = check_output_dir(Path(args.out), "--out")
    check_target_system(args.target_system)
    flights = [read_flight(p) for p in args.flight]  # before flying: a bad record fails at once
    out.mkdir(parents=True, exist_ok=True)
    result: dict = {"connect": None if args.mock_only else args.connect}
    real = mock = None
    if args.mock_only:
        mock = _measure_mock(args.mock_only, gimbal=True)
    else:
        if args.measured:
            real, gimbal = _read_measured(args.measured)
            result["measured"] = args.measured
        else:
            real, gimbal = _measure_vehicle(args.connect, args.target_system)
        result["vehicle"] = real.to_dict()
        result["suggested_keys"] = mock_dynamics_from(real, flights=flights)
        if flights:
            result["flights"] = _flight_rows(flights, real.autopilot, result["suggested_keys"])
        if not args.no_mock:
            mock = _measure_mock(real.autopilot, gimbal)
    if mock is not None:
        result["mock"] = mock.to_dict()
    text = ""
    if real is not None and mock is not None:
        rows = compare(mock, real)
        result["comparison"] = [r.__dict__ for r in rows]
        text = format_table(rows, "mock", f"{real.autopilot} SITL")
        agree = sum(1 for r in rows if r.agrees)
        measured = sum(1 for r in rows if r.agrees is not None)
        text += f"\n\n{agree} of {measured} measured quantities agree."
    else:
        one = real or mock
        text = "\n".join(f"- {k}: {v}" for k, v in one.to_dict().items())
    if real is not None:
        text += "\n\nKeys that reproduce the vehicle: " + ", ".join(f"{k} = {v}" for k, v in result["suggested_keys"].items())
    for row in result.get("flights", []):
        s, c = row["suggested"], row["calibrated"]
        text += (f"\n\nflight {row['record']}: model - flown speed, suggested model rms {s['rms_m_s']:.2f} m/s, "
                 f"bias {s['bias_m_s']:+.2f} m/s; the mock's calibrated model rms {c['rms_m_s']:.2f}, "
                 f"bias {c['bias_m_s']:+.2f} m/s")
    (out / "calibration.json").write_text(json.dumps(result, indent=2, default=str) + "\n")
    (out / "calibration.md").write_text(text + "\n")
    print(text)
    return 0
