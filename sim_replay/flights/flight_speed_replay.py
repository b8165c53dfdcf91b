"""Replay a recorded flight's velocity commands on the mock's multirotor model and compare the speeds.

A calibration step (:mod:`.calibration`) tells how an autopilot answers one step and one ramp; a follow flight
asks for something else: a speed held for many seconds under the framing guard's cap, small corrections, a turn.
This module takes the flight record of a real autopilot's flight (``sglafollow replay --connect ... --out DIR``,
``DIR/record.jsonl``), sends each frame's horizontal velocity command to a
:class:`~sim_replay.mock_autopilot.dynamics.MultirotorModel` at the moment the loop sent it (the frame's capture
time plus the loop's latency), heading as the recorded vehicle headed, and compares the model's horizontal speed
with the one the vehicle flew at each frame. The velocity model whose speeds stay closest is the one to fly the
mock with (:func:`.calibration.fit_velocity_model` takes the flights).

Units: seconds from the record's first frame, m/s, radians (NED heading).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional

from common.errors import UserError

#: Integration step of the replay (s).
REPLAY_STEP_S = 0.02


@dataclass(frozen=True)
class RecordedFlight:
    """What a flight record holds for the replay, one entry per frame.

    ``capture_s``: the frame's time (s); ``sent_s``: when its command went out (capture + the loop's latency, s);
    ``vx_body_m_s`` / ``vy_body_m_s``: the command (body forward / right, m/s; None where no setpoint was sent);
    ``yaw_rad``: the vehicle's heading (NED, rad) the frame's telemetry gave; ``speed_m_s``: the horizontal speed the
    vehicle flew (m/s)."""

    path: Path
    capture_s: tuple[float, ...]
    sent_s: tuple[float, ...]
    vx_body_m_s: tuple[Optional[float], ...]
    vy_body_m_s: tuple[Optional[float], ...]
    yaw_rad: tuple[float, ...]
    speed_m_s: tuple[float, ...]


def _number(frame: Mapping, path: str, where: str) -> float:
    value: object = frame
    for key in path.split("."):
        if not isinstance(value, Mapping) or key not in value:
            raise UserError(f"{where}: no {path} (a flight record of `sglafollow replay` has it)")
        value = value[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UserError(f"{where}: {path} is {value!r}, not a finite number")
    return float(value)


def read_flight(path: str | Path) -> RecordedFlight:
    """The commands, headings and flown speeds of the flight record at ``path``; a
    :class:`~common.errors.UserError` naming the file, frame and field where one is missing or not a number."""
    from app.flight_record import read_record

    record = read_record(path)
    if len(record.frames) < 2:
        raise UserError(f"flight record {record.path}: {len(record.frames)} frame(s); a replay needs at least 2")
    capture, sent, vx, vy, yaw, speed = [], [], [], [], [], []
    for frame in record.frames:
        where = f"flight record {record.path}, frame {frame.get('frame', len(capture))}"
        t = _number(frame, "t_s", where)
        capture.append(t)
        sent.append(t + _number(frame, "latency_ms.total", where) / 1000.0)
        sent_setpoint = bool(frame.get("sent", {}).get("setpoint")) if isinstance(frame.get("sent"), Mapping) else False
        vx.append(_number(frame, "command.vx_body_m_s", where) if sent_setpoint else None)
        vy.append(_number(frame, "command.vy_body_m_s", where) if sent_setpoint else None)
        yaw.append(_number(frame, "telemetry.yaw_rad", where))
        speed.append(_number(frame, "truth.vehicle_speed_m_s", where))
    return RecordedFlight(record.path, tuple(capture), tuple(sent), tuple(vx), tuple(vy), tuple(yaw), tuple(speed))


@dataclass(frozen=True)
class SpeedReplay:
    """How the model's horizontal speed compared with the flown one over a flight (m/s): root mean square and mean
    of (model - flown) per frame; positive bias: the model flies faster than the vehicle did."""

    rms_m_s: float
    bias_m_s: float
    frames: int


def replay_on_model(dynamics: Mapping[str, float | str], flight: RecordedFlight,
                    step_s: float = REPLAY_STEP_S) -> SpeedReplay:
    """Fly ``flight``'s commands on the mock's multirotor model with ``dynamics``
    (:class:`~sim_replay.mock_autopilot.config.DynamicsConfig` keys), from the vehicle's first recorded speed, its
    heading set to the recorded one at each frame, and compare the horizontal speeds frame by frame. Each command
    holds from the moment it was sent until the next one; the vertical command is left out (horizontal speed
    only)."""
    from sim_replay.mock_autopilot.config import DynamicsConfig
    from sim_replay.mock_autopilot.dynamics import MultirotorModel, VehicleState

    model = MultirotorModel(DynamicsConfig(**dynamics), VehicleState(position_ned_m=[0.0, 0.0, -20.0],
                                                                      on_ground=False))
    yaw0 = flight.yaw_rad[0]
    model.state.yaw_rad = yaw0
    model.state.velocity_ned_m_s[0] = flight.speed_m_s[0] * math.cos(yaw0)
    model.state.velocity_ned_m_s[1] = flight.speed_m_s[0] * math.sin(yaw0)
    commands = sorted((s, x, y) for s, x, y in zip(flight.sent_s, flight.vx_body_m_s, flight.vy_body_m_s)
                      if x is not None and y is not None)
    fwd = right = 0.0
    nxt, t = 0, flight.capture_s[0]
    sq = total = 0.0
    for capture, yaw, flown in zip(flight.capture_s, flight.yaw_rad, flight.speed_m_s):
        while t < capture - 1e-9:
            while nxt < len(commands) and commands[nxt][0] <= t:
                _, fwd, right = commands[nxt]
                nxt += 1
            model.state.yaw_rad = yaw
            c, s = math.cos(yaw), math.sin(yaw)
            model.set_target((fwd * c - right * s, fwd * s + right * c, 0.0), 0.0)
            model.step(step_s, True)
            t += step_s
        err = math.hypot(model.state.velocity_ned_m_s[0], model.state.velocity_ned_m_s[1]) - flown
        sq += err * err
        total += err
    n = len(flight.capture_s)
    return SpeedReplay(math.sqrt(sq / n), total / n, n)
