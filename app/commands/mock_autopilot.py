"""``sglafollow mock-autopilot``: run the mocked autopilot standalone (for the app, MAVProxy or a GCS).

This is the composition root: it is the one place in ``app`` that uses ``sim_replay``, and it imports
``sim_replay.mock_autopilot`` lazily inside :func:`run` so that ``app`` does not depend on ``sim_replay``
at module level (the layering rule).
"""
from __future__ import annotations

import argparse
import logging
import time

from app.commands.number_options import check_positive
from common.errors import UserError


def check_listen_url(url: str) -> None:
    """``SCHEME:HOST:PORT`` with a port 1..65535 (the mock checks the scheme); a :class:`UserError` naming
    the value otherwise."""
    parts = url.split(":")
    if len(parts) < 3:
        return  # no port: the mock's own check names the accepted forms
    port = parts[-1]
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise UserError(f"--listen {url}: port {port!r} must be a number 1..65535")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``mock-autopilot`` subcommand."""
    p = subparsers.add_parser("mock-autopilot", help="run a simulated ArduPilot/PX4 vehicle on a MAVLink socket",
                              description="Simulated ArduPilot Copter or PX4 multirotor speaking MAVLink 2.")
    p.add_argument("--listen", action="append", required=True, metavar="URL",
                   help="socket to serve, e.g. udpin:127.0.0.1:14550 or tcpin:127.0.0.1:5760 (repeatable; "
                        "messages are routed between several)")
    p.add_argument("--personality", choices=("ardupilot", "px4"), required=True)
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per real second (default 1)")
    p.add_argument("--sysid", type=int, default=1, help="vehicle MAVLink system id (default 1)")
    p.add_argument("--gimbal", choices=("v2", "legacy", "none"), default="v2", help="gimbal protocol (default v2)")
    p.add_argument("--gimbal-mount", choices=("stabilised", "body-fixed"), default="stabilised",
                   help="stabilised: the gimbal holds its pitch relative to the horizon (ArduPilot's servo mount, "
                        "gimbal devices); body-fixed: a tilt servo that pitches with the vehicle (default stabilised)")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many real seconds (default: run until Ctrl-C)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build the mock from the arguments and run it in the foreground."""
    # Lazy import on purpose: the CLI is the composition root; app must not import sim_replay at module level.
    from sim_replay.mock_autopilot import GimbalModelConfig, MockAutopilot, MockConfig

    check_positive(args.duration, "--duration", "real seconds")
    for url in args.listen:
        check_listen_url(url)
    if not 1 <= args.sysid <= 255:
        raise UserError(f"--sysid {args.sysid} must be 1..255")
    cfg = MockConfig(personality=args.personality, listen=tuple(args.listen), speedup=args.speedup,
                     system_id=args.sysid,
                     gimbal=GimbalModelConfig(protocol=args.gimbal, stabilised=args.gimbal_mount == "stabilised"))
    try:
        mock = MockAutopilot(cfg)
    except OSError as exc:
        raise UserError(f"--listen {args.listen}: cannot open socket: {exc}") from None
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    print(f"mock-autopilot: {args.personality} system {args.sysid} on {', '.join(args.listen)} "
          f"(speedup {args.speedup:g}); Ctrl-C to stop", flush=True)
    deadline = None if args.duration is None else time.monotonic() + args.duration
    mock.run_forever(should_stop=lambda: deadline is not None and time.monotonic() >= deadline)
    return 0
