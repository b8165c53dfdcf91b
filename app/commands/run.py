"""``sglafollow run``: the onboard command. Camera frames in, MAVLink setpoints out.

    sglafollow run --connect udpin:0.0.0.0:14550 --source 0 --checkpoint sglatrack.pth.tar
    sglafollow run --connect /dev/ttyAMA0,921600 --source "rtsp://192.168.144.25:8554/main.264" \\
                   --config follow.toml --record flight.jsonl --video flight.mp4

The target comes from the ground station (MAVLink camera-tracking TRACK_RECTANGLE / TRACK_POINT to component
100 of the vehicle's system, ``--target-system``: the app's components share the vehicle's system id) or from
``--init-box`` on the first frame. Following starts only when the pilot puts the vehicle in GUIDED
(ArduPilot) or OFFBOARD (PX4); the app never arms, takes off or changes mode. Ctrl-C / SIGTERM: brake once,
release the gimbal, close the record and video, exit.
"""
from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from typing import Optional

from app.commands.number_options import add_target_system_option, check_frame_rate, check_target_system
from app.commands.tracker_options import FOLLOW_TEMPLATE_UPDATE_FRAMES, add_tracker_options, tracker_spec
from common.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="onboard follow loop: camera -> tracker -> controller -> MAVLink",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", required=True, metavar="URL",
                   help="autopilot connection (pymavlink URL: udpin:HOST:PORT, udpout:, tcp:, /dev/ttyX,BAUD)")
    add_target_system_option(p)
    p.add_argument("--source", required=True, metavar="SRC",
                   help="camera: device index, video file, rtsp:// URL, GStreamer pipeline, image folder/pattern")
    p.add_argument("--config", metavar="FILE", help="control configuration (TOML/YAML, see `sglafollow config`)")
    p.add_argument("--init-box", metavar="X,Y,W,H", help="target box in the first frame (pixels)")
    p.add_argument("--record", metavar="FILE", help="write the flight record (JSON lines)")
    p.add_argument("--video", metavar="FILE", help="write the annotated video")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of image sequences (default 30)")
    add_tracker_options(p, FOLLOW_TEMPLATE_UPDATE_FRAMES)
    p.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--gcs-sysid", type=int, action="append", metavar="ID",
                   help="ground-station system id allowed to send tracking commands (repeatable; default 255, 245)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key file (enables signing)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    from app.commands.track import parse_box
    from app.flight_record import RecordHeader
    from app.follow_session import FollowSession
    from app.link_setup import link_config_for
    from app.live_sources import open_live_source
    from app.mavlink.config import CameraTrackingConfig, SigningConfig
    from app.mavlink.errors import LinkError
    from app.mavlink.link import AutopilotLink
    from app.mavlink.signing import load_signing_key
    from app.output_paths import check_output_file, check_video_file
    from control.config import ControlConfig
    from control.config_io import load_config
    from tracker.factory import build_tracker

    # Every user input is checked before any thread or native resource (camera reader, socket) exists: an
    # error then exits 2 cleanly (a camera thread still running at interpreter exit aborts the process).
    init_box = parse_box(args.init_box) if args.init_box else None
    if args.max_frames is not None and args.max_frames < 1:
        raise UserError(f"--max-frames must be >= 1, got {args.max_frames}")
    check_frame_rate(args.fps)
    if args.record:
        check_output_file(args.record, "--record", "flight record")
    if args.video:
        check_video_file(args.video, "--video")
    control = load_config(args.config) if args.config else ControlConfig()
    extra = {}
    if args.gcs_sysid:
        extra["camera_tracking"] = CameraTrackingConfig(gcs_system_ids=tuple(args.gcs_sysid))
    if args.signing_key:
        extra["signing"] = SigningConfig(key_file=args.signing_key)
        load_signing_key(args.signing_key)  # a missing or malformed key file fails here
    # A companion computer is a component of the vehicle: it shares the vehicle's system id (its camera is
    # (vehicle, 100), where a ground station addresses it).
    vehicle = check_target_system(args.target_system)
    link_config = link_config_for(args.connect, control, target_system=vehicle, system_id=vehicle, **extra)
    spec = tracker_spec(args)
    if spec.note:
        logging.getLogger("sglafollow").warning(spec.note)
    tracker = build_tracker(spec)
    tracker_name = spec.name
    source = open_live_source(args.source, fps=args.fps)
    try:
        link = AutopilotLink.connect(args.connect, link_config)
    except BaseException as exc:
        source.close()  # no link: stop the camera reader thread before the error propagates
        if isinstance(exc, LinkError):
            raise UserError(f"cannot connect to the autopilot at {args.connect}: {exc}") from None
        raise
    stop = threading.Event()
    reason = {"text": "end of source"}

    def on_signal(signum: int, _frame: object) -> None:
        reason["text"] = f"signal {signal.Signals(signum).name}"
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    session: Optional[FollowSession] = None
    t_last = 0.0

    def close_io() -> None:
        link.close()
        source.close()

    try:
        first = source.read(timeout_s=10.0)
        if first is None:
            raise UserError(f"no frame from {source.description} within 10 s")
        h, w = first.image.shape[:2]
        header = RecordHeader(image_size=(w, h), tracker=tracker_name, source=source.description, control=control,
                              connect=args.connect)
        session = FollowSession(tracker, header, link, record_path=args.record, video_path=args.video,
                                video_fps=args.fps)
        loop = session.loop
        if init_box is not None:
            if not loop.select_target(first, init_box):
                raise UserError(f"--init-box {args.init_box} was rejected for the first frame ({w}x{h})")
        print(f"sglafollow run: {source.description} -> {args.connect} ({link.autopilot.value if link.autopilot else '?'}, "
              f"mode {link.telemetry.mode}); waiting for a target and the follow mode", file=sys.stderr)
        frame = first
        n = 0
        while not stop.is_set():
            t_last = frame.timestamp_s if frame is not None else source.now_s()
            loop.process(frame, t_last)
            n += 1
            if args.max_frames is not None and n >= args.max_frames:
                reason["text"] = f"--max-frames {args.max_frames} reached"
                break
            if frame is None and source.ended:
                reason["text"] = f"camera ended ({source.error or 'end of source'})"
                break
            frame = source.read(timeout_s=loop.config.camera_timeout_s)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if session is not None:
            # The link and the camera close after the brake and before the footer (its final drop count).
            session.end(t_last, reason["text"], f"app stopping: {reason['text']}", then=close_io,
                        dropped_frames=lambda: source.dropped)
        else:
            close_io()
    loop = session.loop
    print(f"sglafollow run: stopped ({reason['text']}); {loop.frames} frames, "
          f"{source.dropped} dropped, {loop.setpoints_sent} setpoints sent", file=sys.stderr)
    return 0
