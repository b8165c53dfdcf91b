"""Fixed-camera framing guard: bound the forward speed command so the vehicle's tilt keeps the target in frame.

A camera fixed to the body tilts with the vehicle: to accelerate forward, and to hold a speed against drag, a
multirotor pitches nose-down and the view moves down, so the target moves *up* in the image (and down when it
brakes). Without a gimbal nothing else can undo that, so the forward speed command is the only lever.

Model (pitch positive nose-up, as in telemetry; tilt ``delta = -pitch`` positive nose-down; radians, m/s):

* the autopilot's velocity loop answers a forward speed command ``v_sp`` at forward speed ``v`` with an
  acceleration ``a = (v_sp - v) / velocity_response_s``;
* the airframe then holds a nose-down tilt ``delta = atan((a + drag_per_s * v) / (g + vertical_drag_per_s * w))``
  at climb rate ``w`` (m/s, up positive): climbing against a vertical drag takes more vertical thrust, and the same
  horizontal force then comes with less tilt (a guard that ignored it read PX4 SIH's smaller tilt while climbing as
  braking, and held the speed back);
* tilting by ``d`` moves the image content by ``d`` vertically (up for nose-down).

The box's top edge at ``e_top`` (rad below the optical axis, negative above it) may move up to ``margin_deg``
inside the top edge (``-(vfov/2 - margin)``), its bottom edge down to ``vfov/2 - margin``. That bounds the tilt
to ``[delta_now - room_up, delta_now + room_down]`` and so the command to ``[v + tau * a_min, v + tau * a_max]``.
The bound is recomputed every frame from the measured pitch and box, so model errors are corrected by feedback.

The guard only shapes *changes* of speed: it never asks for less than the current forward speed when the target
is near the top edge, nor for more when it is near the bottom. A target that recedes also rises in the image
(geometry, not tilt); braking for it would make it recede further. What keeps a receding target in frame is a
mount pitch that fits both hover and cruise tilt (:func:`recommended_fixed_pitch_deg`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from control.boxes import BoxXYWH
from control.camera_model import CameraIntrinsics
from control.config import FramingConfig

#: Gravity (m/s^2).
GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class FramingBound:
    """The forward speed range (m/s, yaw-aligned body frame) the tilt budget allows this frame.

    Attributes:
        min_m_s, max_m_s: the allowed forward speed command range (m/s).
        room_down_rad: how much more nose-down tilt the target's box allows (rad; negative: already too far).
        room_up_rad: how much more nose-up tilt it allows (rad).
    """

    min_m_s: float
    max_m_s: float
    room_down_rad: float
    room_up_rad: float

    def apply(self, vx_m_s: float) -> float:
        """``vx_m_s`` (m/s) clamped to the range."""
        return min(max(vx_m_s, self.min_m_s), self.max_m_s)


def vertical_thrust_m_s2(climb_rate_m_s: float, vertical_drag_per_s: float) -> float:
    """Vertical thrust acceleration (m/s^2) that holds a climb of ``climb_rate_m_s`` (m/s, up positive) against a
    vertical drag ``vertical_drag_per_s`` (1/s): ``g + drag x w``, at least ``g / 2``."""
    return max(0.5 * GRAVITY_M_S2, GRAVITY_M_S2 + vertical_drag_per_s * climb_rate_m_s)


def steady_tilt_rad(accel_m_s2: float, speed_m_s: float, drag_per_s: float, climb_rate_m_s: float = 0.0,
                    vertical_drag_per_s: float = 0.0) -> float:
    """Nose-down tilt (rad) of a multirotor accelerating at ``accel_m_s2`` (m/s^2, forward) at ``speed_m_s``
    (m/s, forward) against linear drag ``drag_per_s`` (1/s), climbing at ``climb_rate_m_s`` (m/s, up positive)
    against ``vertical_drag_per_s`` (1/s)."""
    return math.atan2(accel_m_s2 + drag_per_s * speed_m_s, vertical_thrust_m_s2(climb_rate_m_s, vertical_drag_per_s))


def framing_bound(config: FramingConfig, box_xywh: BoxXYWH, intrinsics: CameraIntrinsics, pitch_rad: float,
                  forward_speed_m_s: float, climb_rate_m_s: float = 0.0) -> FramingBound | None:
    """The forward speed range that keeps ``box_xywh`` (pixels) in frame, or ``None`` when the box is taller than
    the allowed window (no tilt keeps it inside: the guard does not constrain).

    Args:
        config: the guard's parameters.
        box_xywh: the target's (filtered) box in the image (pixels).
        intrinsics: the camera (pixels).
        pitch_rad: the vehicle's pitch now (rad, nose-up positive).
        forward_speed_m_s: the vehicle's speed along its yaw-aligned forward axis now (m/s).
        climb_rate_m_s: the vehicle's vertical speed now (m/s, up positive).
    """
    x, y, w, h = box_xywh
    cx = x + w / 2.0
    _, top = intrinsics.pixel_to_angles(cx, y)
    _, bottom = intrinsics.pixel_to_angles(cx, y + h)
    half_up = math.atan(intrinsics.cy_px / intrinsics.fy_px) - config.margin_rad
    half_down = math.atan((intrinsics.height_px - intrinsics.cy_px) / intrinsics.fy_px) - config.margin_rad
    room_down = top + half_up  # nose-down tilt moves the top edge up by as much
    room_up = half_down - bottom
    if room_down + room_up < 0.0:
        return None
    tilt_now = -pitch_rad
    cap = config.max_tilt_rad
    tilt_max = min(max(tilt_now + room_down, -cap), cap)
    tilt_min = min(max(tilt_now - room_up, -cap), cap)
    drag = config.drag_per_s * forward_speed_m_s
    tau = config.velocity_response_s
    up = vertical_thrust_m_s2(climb_rate_m_s, config.vertical_drag_per_s)
    a_max = max(0.0, up * math.tan(tilt_max) - drag)  # never brake for framing (see the module doc)
    a_min = min(0.0, up * math.tan(tilt_min) - drag)  # never speed up for framing
    return FramingBound(forward_speed_m_s + tau * a_min, forward_speed_m_s + tau * a_max, room_down, room_up)


def recommended_fixed_pitch_deg(height_m: float, distance_m: float, cruise_speed_m_s: float,
                                drag_per_s: float) -> float:
    """A fixed mount's pitch (degrees relative to the body, negative = down) for following at ``distance_m``
    (horizontal, m) from ``height_m`` (m) up to ``cruise_speed_m_s`` (m/s): the target's depression angle less
    half the cruise tilt, so it sits as far below the image centre at hover as above it at cruise."""
    if height_m <= 0.0 or distance_m <= 0.0 or cruise_speed_m_s < 0.0 or drag_per_s < 0.0:
        raise ValueError(f"need height_m > 0, distance_m > 0, cruise_speed_m_s >= 0, drag_per_s >= 0; got "
                         f"{height_m}, {distance_m}, {cruise_speed_m_s}, {drag_per_s}")
    depression = math.atan2(height_m, distance_m)
    cruise_tilt = steady_tilt_rad(0.0, cruise_speed_m_s, drag_per_s)
    return -math.degrees(depression - cruise_tilt / 2.0)


class FramingHeight:
    """Framing by height (fixed camera): an offset (m, >= 0) added to the follow height.

    A target that falls behind rises in the image of a fixed camera and no tilt can bring it back; a higher
    viewpoint at the same distance looks at it more steeply. While the box's top edge is within
    ``comfort_deg`` of the top margin (``room_down < comfort``) the offset grows at up to
    ``height_offset_rate_m_s`` (in proportion to how far into the band the edge is); while the bottom edge is
    within the band at the bottom it shrinks; it stays within ``[0, max_height_offset_m]``.
    """

    def __init__(self, config: FramingConfig) -> None:
        self.config = config
        self.offset_m = 0.0

    def reset(self) -> None:
        self.offset_m = 0.0

    def update(self, bound: FramingBound | None, dt_s: float) -> float:
        """The offset (m) after ``dt_s`` seconds with the box's rooms of ``bound`` (None: unchanged)."""
        c = self.config
        if c.max_height_offset_m <= 0.0 or bound is None or dt_s <= 0.0:
            return self.offset_m
        comfort = c.comfort_rad
        if bound.room_down_rad < comfort:
            self.offset_m += c.height_offset_rate_m_s * dt_s * min(1.0, (comfort - bound.room_down_rad) / comfort)
        elif bound.room_up_rad < comfort:
            self.offset_m -= c.height_offset_rate_m_s * dt_s * min(1.0, (comfort - bound.room_up_rad) / comfort)
        self.offset_m = min(max(self.offset_m, 0.0), c.max_height_offset_m)
        return self.offset_m
