"""``sglafollow calibrate-mock``: fly the same command sequence on a real autopilot (a SITL) and on the mocked
autopilot of the same kind, and print how their responses compare.

    sglafollow calibrate-mock --connect tcp:127.0.0.1:5760 --out results/calibration/ardupilot
    sglafollow calibrate-mock --connect udpin:127.0.0.1:14540 --out results/calibration/px4

SIMULATION ONLY: it arms the vehicle behind --connect and takes off (a SITL standing on the ground, ready to
arm). The sequence (take-off, forward velocity and yaw-rate steps, a gimbal step when there is a gimbal,
setpoint loss at speed, a refused take-off while disarmed) is :mod:`sim_replay.flights.calibration`. The mock is flown
with the same gimbal presence as the vehicle. Writes ``calibration.json`` (both measurements, the comparison and
the mock / framing keys that reproduce the real vehicle) and ``calibration.md`` (the table) to ``--out``.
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
    p.add_argument("--connect", required=True, metavar="URL",
                   help="pymavlink URL of the SITL (ArduPilot: tcp:127.0.0.1:5760; PX4: udpin:127.0.0.1:14540)")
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


def run(args: argparse.Namespace) -> int:
    from app.output_paths import check_output_dir
    from common.errors import UserError
    from sim_replay.flights.calibration import compare, format_table, mock_dynamics_from

    out = check_output_dir(Path(args.out), "--out")
    out.mkdir(parents=True, exist_ok=True)
    check_target_system(args.target_system)
    result: dict = {"connect": None if args.mock_only else args.connect}
    real = mock = None
    if args.mock_only:
        mock = _measure_mock(args.mock_only, gimbal=True)
    else:
        real, gimbal = _measure_vehicle(args.connect, args.target_system)
        result["vehicle"] = real.to_dict()
        result["suggested_keys"] = mock_dynamics_from(real)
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
    (out / "calibration.json").write_text(json.dumps(result, indent=2, default=str) + "\n")
    (out / "calibration.md").write_text(text + "\n")
    print(text)
    return 0
