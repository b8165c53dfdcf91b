"""``sglafollow replay``: the main job. A closed-loop simulated flight of a scenario, or an offline re-run of a
flight record with (possibly) different gains.

    sglafollow replay                                   # built-in 'default' scenario, mocked ArduPilot
    sglafollow replay --scenario occlusion_trees --personality px4 --out results/px4
    sglafollow replay --connect udpin:0.0.0.0:14550     # fly a running SITL (sets mode, arms, takes off)
    sglafollow replay --record results/replay/default/record.jsonl --config gains.toml

    sglafollow replay --fault link-cut@5:8 --fault mode-change@12 --fault camera-stall@20:22

The flight writes ``record.jsonl``, ``video.mp4``, ``metrics.json``, PNG plots and ``index.html`` to ``--out``.
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from pathlib import Path
from typing import Optional

from app.commands.control_options import load_control_config, simulation_base_config
from app.commands.number_options import (add_mock_latency_option, add_target_system_option, check_positive,
                                         check_target_system, mock_latency_s)
from app.commands.replay_faults import FAULT_KINDS, fault_options
from app.commands.tracker_options import FOLLOW_TEMPLATE_UPDATE_FRAMES, add_tracker_options, tracker_spec
from common.errors import UserError

# The command line is the composition root: only here may `app` reach into `sim_replay` (lazily, inside
# the functions), so that the app package itself never depends on the simulation harness.


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="closed-loop simulated flight (default) or re-run of a flight record",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="default", metavar="NAME|FILE",
                   help="built-in scenario name or a scenario .toml file (default: default)")
    p.add_argument("--list-scenarios", action="store_true", help="list the built-in scenarios and exit")
    p.add_argument("--personality", default="ardupilot", choices=("ardupilot", "px4"),
                   help="mocked autopilot personality (default ardupilot)")
    p.add_argument("--connect", metavar="URL",
                   help="fly a running SITL or mock at this pymavlink URL instead of starting the mock "
                        "(simulation only: replay sets the follow mode, arms and takes off that vehicle)")
    add_target_system_option(p)
    add_tracker_options(p, FOLLOW_TEMPLATE_UPDATE_FRAMES)
    p.add_argument("--config", metavar="FILE", help="control configuration (TOML/YAML, see `sglafollow config`)")
    p.add_argument("--out", metavar="DIR", help="output folder (default results/replay/<scenario>)")
    p.add_argument("--seed", type=int, help="seed for textures, sprites and noise (default: the scenario's)")
    p.add_argument("--duration", type=float, metavar="S", help="flight length in simulated seconds")
    p.add_argument("--speedup", type=float, default=20.0, help="mock's maximum time rate (default 20)")
    add_mock_latency_option(p)
    p.add_argument("--no-video", action="store_true", help="do not write the annotated video")
    p.add_argument("--fault", action="append", metavar="KIND@START[:END]",
                   help=f"inject a fault at scenario times in seconds (repeatable; kinds: {', '.join(FAULT_KINDS)}), "
                        "e.g. link-cut@5:8, mode-change@12, camera-stall@20:22; see docs/replay.md")
    p.add_argument("--record", metavar="FILE", help="re-run this flight record offline instead of flying")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


#: Longest flight ``--duration`` accepts, simulated seconds (a day).
MAX_DURATION_S = 86400.0


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    check_positive(args.duration, "--duration", "simulated seconds", MAX_DURATION_S)
    check_positive(args.speedup, "--speedup", "simulated seconds per real second")
    latency = mock_latency_s(args.mock_latency)
    if args.connect and latency != 0.0:
        raise UserError("--mock-latency applies to the mocked autopilot only: a --connect vehicle flies in real time, "
                        "with the loop's real latency")
    if args.record:
        flight_only = [o for o, given in (("--fault", args.fault), ("--duration", args.duration is not None),
                                          ("--connect", args.connect), ("--list-scenarios", args.list_scenarios),
                                          ("--mock-latency", latency != 0.0))
                       if given]
        if flight_only:
            raise UserError(f"--record re-runs a recorded flight offline; {', '.join(flight_only)} "
                            f"apply to a simulated flight only")
        return _rerun(args)
    from sim_replay.synthetic.scenario import builtin_scenarios, load_scenario

    if args.list_scenarios:
        for name in builtin_scenarios():
            print(f"{name:<22} {load_scenario(name).description}")
        return 0
    scenario = load_scenario(args.scenario)
    if args.seed is not None:
        scenario = dataclasses.replace(scenario, seed=args.seed)
    return _fly(args, scenario, latency)


def _fly(args: argparse.Namespace, scenario, latency: Optional[float]) -> int:
    from app.output_paths import check_output_dir
    from sim_replay.flights.closed_loop import FlightOptions, control_for_scenario, fly
    from sim_replay.report import write_report

    out = check_output_dir(args.out or Path("results") / "replay" / scenario.name, "--out", "flight report")
    faults = fault_options(args.fault, args.duration if args.duration is not None else scenario.duration_s,
                           args.connect)
    # Replay's defaults: a gimbal and a height are known, so the distance is estimated from the ground plane.
    control = control_for_scenario(simulation_base_config(args.config), scenario)
    from tracker.factory import build_tracker

    spec = tracker_spec(args)
    tracker, tracker_name, note = build_tracker(spec), spec.name, spec.note
    _make_folder(out)
    record = out / "record.jsonl"
    video = None if args.no_video else out / "video.mp4"
    if not args.quiet:
        where = args.connect or f"mocked {args.personality}"
        print(f"replay: scenario '{scenario.name}' ({scenario.description}), vehicle: {where}, "
              f"tracker: {tracker_name}", file=sys.stderr)
        if note:
            print(note, file=sys.stderr)
    t0 = time.monotonic()
    from app.mavlink.errors import LinkError

    try:
        result = fly(scenario, tracker, tracker_name, control,
                     FlightOptions(personality=args.personality, connect=args.connect, speedup=args.speedup,
                                   duration_s=args.duration, record_path=record, video_path=video,
                                   progress=not args.quiet, target_system=check_target_system(args.target_system),
                                   mock_latency_s=latency, **faults))
    except LinkError as exc:  # no vehicle at the URL, a refused command, a set-up step that never completed
        where = f"the vehicle at {args.connect}" if args.connect else f"the mocked {args.personality}"
        raise UserError(f"replay with {where} failed: {exc}") from None
    summary = write_report(record, out, video_path=video)
    wall = time.monotonic() - t0
    _print_summary(summary, result, wall, tracker_name, note, out)
    for event in result.events:
        print(f"  fault: {event}")
    return 0


def _make_folder(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create the folder ({exc.strerror})") from None


def _fmt(v: object, unit: str = "", digits: int = 2) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.{digits}f}{unit}"
    return f"{v}{unit}"


def _print_summary(summary, result, wall: float, tracker_name: str, note: str, out: Path) -> None:
    m = summary.metrics
    rows = [("simulated time", _fmt(result.sim_s, " s", 1)), ("wall time", _fmt(wall, " s", 1)),
            ("frames", _fmt(result.frames)), ("tracker", tracker_name),
            ("final state", result.final_state), ("setpoints sent", _fmt(result.setpoints_sent))]
    tr = m.tracking
    if tr is not None:
        rows += [("tracking success AUC", _fmt(tr.success_auc, "", 3)), ("precision @20 px", _fmt(tr.precision_20px, "", 3))]
    rows.append(("target in frame", _fmt(m.target_in_frame_ratio * 100 if m.target_in_frame_ratio is not None else None, " %", 0)))
    if m.centring_error is not None:
        rows.append(("centring error (mean)", _fmt(m.centring_error.mean_px, " px", 1)))
    if m.distance_error is not None:
        rows.append(("distance error (mean)", _fmt(m.distance_error.mean_m, " m", 1)))
    rows.append(("lost episodes", _fmt(m.lost_episodes.count)))
    for key in ("total",):
        lat = m.latency.get(key)
        if lat is not None:
            rows.append(("latency p50 / p99", f"{lat.p50_ms:.1f} / {lat.p99_ms:.1f} ms"))
    width = max(len(r[0]) for r in rows)
    print("\n".join(f"  {k:<{width}}  {v}" for k, v in rows))
    if note:
        print(f"  note: {note}")
    print(f"  report: {out / 'index.html'}")


def _rerun(args: argparse.Namespace) -> int:
    from app.flight_record import read_record
    from app.output_paths import check_output_dir
    from app.record_replay import recorded_control_config, rerun, write_rerun_record

    record = read_record(args.record)  # first: the errors of the input name the input record
    out = check_output_dir(args.out or Path(args.record).with_name("rerun"), "--out", "re-run record")
    if out.resolve() == Path(args.record).resolve().parent and Path(args.record).name == "record.jsonl":
        raise UserError(f"--out {out}: would overwrite the input record {args.record}; give another folder")
    control = load_control_config(args.config) or recorded_control_config(record)
    result = rerun(record, control)
    _make_folder(out)
    path = write_rerun_record(record, result, out / "record.jsonl", control)
    print(f"re-ran {result.compared_frames} frames of {args.record} with "
          f"{'the recorded configuration' if args.config is None else args.config}")
    if result.identical:
        print("filter and controller outputs: identical to the recorded flight")
    else:
        print(f"filter and controller outputs: {result.differing_frames} of {result.compared_frames} frames differ "
              f"({result.state_changes} with a different follow state)")
        for k, v in result.max_abs_diff.items():
            if v:
                print(f"  max |difference| {k}: {v:.4g}")
    from sim_replay.report import write_report

    write_report(path, out)
    print(f"new record: {path}; report: {out / 'index.html'}")
    return 0
