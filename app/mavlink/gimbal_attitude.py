"""Decoding GIMBAL_DEVICE_ATTITUDE_STATUS as the MAVLink gimbal protocol v2 defines it.

The message's quaternion ``q`` (w, x, y, z) is the gimbal's attitude with roll and pitch relative to the
horizon (earth frame) and yaw either relative to the vehicle's heading ("vehicle frame": the earth frame
rotated by the heading) or relative to north ("earth frame"):

* flag ``GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME`` (32): yaw relative to the heading;
* flag ``GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME`` (64): yaw relative to north;
* neither (older senders): relative to north if ``GIMBAL_DEVICE_FLAGS_YAW_LOCK`` (4) is set, else relative
  to the heading.

The follow logic's camera model takes angles relative to the vehicle *body* (pitch and yaw of the optical
axis in body FRD), so :func:`body_relative_angles` rotates the decoded attitude into the body with the
vehicle's roll, pitch and yaw. Angles in radians; pitch positive up, yaw positive right (clockwise seen
from above).

Note (ArduPilot 4.7 servo mounts, ``MNTn_TYPE 1``): the quaternion carries the servo demands, i.e. angles
relative to the body, while the flags say roll/pitch are earth-frame. The decoding here follows the
protocol; the difference is the vehicle's lean (a few degrees in cruise).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from app.mavlink.dialect import mav
from app.mavlink.geometry import quaternion_to_euler, wrap_pi
from control.camera_model import ned_from_body, rot_x, rot_y, rot_z

YAW_IN_VEHICLE_FRAME = int(mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)
YAW_IN_EARTH_FRAME = int(mav.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME)
YAW_LOCK = int(mav.GIMBAL_DEVICE_FLAGS_YAW_LOCK)


@dataclass(frozen=True)
class GimbalAttitude:
    """A gimbal attitude decoded from GIMBAL_DEVICE_ATTITUDE_STATUS.

    Attributes:
        roll_rad, pitch_rad: relative to the horizon (earth frame), radians (pitch positive up).
        yaw_heading_rad: optical-axis yaw relative to the vehicle heading (radians, right positive).
        yaw_frame: ``vehicle`` or ``earth``: the frame the sender used for yaw.
    """

    roll_rad: float
    pitch_rad: float
    yaw_heading_rad: float
    yaw_frame: str


def yaw_frame(flags: int) -> str:
    """``vehicle`` or ``earth``: the frame of the yaw in a GIMBAL_DEVICE_ATTITUDE_STATUS with ``flags``."""
    if flags & YAW_IN_EARTH_FRAME and not flags & YAW_IN_VEHICLE_FRAME:
        return "earth"
    if flags & YAW_IN_VEHICLE_FRAME:
        return "vehicle"
    return "earth" if flags & YAW_LOCK else "vehicle"


def decode_attitude_status(q: Sequence[float], flags: int, vehicle_yaw_rad: Optional[float]) -> Optional[GimbalAttitude]:
    """Decode the quaternion ``q`` (w, x, y, z) and ``flags``; ``None`` when the yaw is earth-frame and the
    vehicle's yaw is not known yet (the yaw relative to the heading cannot be formed) or ``q`` is not finite."""
    if len(q) != 4 or not all(math.isfinite(float(v)) for v in q):
        return None
    roll, pitch, yaw = quaternion_to_euler(q)
    frame = yaw_frame(int(flags))
    if frame == "earth":
        if vehicle_yaw_rad is None or not math.isfinite(vehicle_yaw_rad):
            return None
        yaw = wrap_pi(yaw - vehicle_yaw_rad)
    return GimbalAttitude(roll, pitch, yaw, frame)


def body_relative_angles(att: GimbalAttitude, vehicle_roll_rad: float, vehicle_pitch_rad: float) -> tuple[float, float]:
    """(pitch, yaw) of the camera's optical axis relative to the vehicle body (radians), from the decoded
    attitude and the vehicle's roll and pitch (the heading cancels: ``att`` is heading-relative)."""
    cam_in_heading_frame = rot_z(att.yaw_heading_rad) @ rot_y(att.pitch_rad) @ rot_x(att.roll_rad)
    body_in_heading_frame = ned_from_body(vehicle_roll_rad, vehicle_pitch_rad, 0.0)
    axis = (body_in_heading_frame.T @ cam_in_heading_frame)[:, 0]  # optical axis in body FRD
    pitch = math.atan2(-float(axis[2]), math.hypot(float(axis[0]), float(axis[1])))
    yaw = math.atan2(float(axis[1]), float(axis[0]))
    return pitch, yaw


def optical_axis_ned(att: GimbalAttitude, vehicle_yaw_rad: float) -> np.ndarray:
    """Unit optical axis in NED for the decoded attitude and the vehicle's yaw (for checks and rendering)."""
    return (rot_z(vehicle_yaw_rad + att.yaw_heading_rad) @ rot_y(att.pitch_rad) @ rot_x(att.roll_rad))[:, 0]


def horizon_angles(body_pitch_rad: float, body_yaw_rad: float, vehicle_roll_rad: float,
                   vehicle_pitch_rad: float) -> tuple[float, float]:
    """The inverse of :func:`body_relative_angles` for a camera without roll: (pitch relative to the horizon,
    yaw relative to the heading) of the optical axis at body-relative ``(body_pitch_rad, body_yaw_rad)``, the
    frame GIMBAL_MANAGER_SET_PITCHYAW angles are given in (without GIMBAL_MANAGER_FLAGS_YAW_LOCK)."""
    axis = (ned_from_body(vehicle_roll_rad, vehicle_pitch_rad, 0.0) @ rot_z(body_yaw_rad) @ rot_y(body_pitch_rad))[:, 0]
    return (math.atan2(-float(axis[2]), math.hypot(float(axis[0]), float(axis[1]))),
            math.atan2(float(axis[1]), float(axis[0])))
