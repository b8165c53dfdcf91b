"""Configuration of the mocked autopilot. Times are *simulated* seconds unless the name says ``real``."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from common.errors import UserError

PERSONALITIES = ("ardupilot", "px4")

#: Telemetry the mock streams by default (message name -> rate in simulated Hz). A ground station or the
#: app may change any of them with MAV_CMD_SET_MESSAGE_INTERVAL.
DEFAULT_TELEMETRY_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 10.0,
    "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "GLOBAL_POSITION_INT": 5.0,
    "HOME_POSITION": 0.5,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 2.0,
    "EXTENDED_SYS_STATE": 2.0,
    "GIMBAL_DEVICE_ATTITUDE_STATUS": 5.0,
    "GIMBAL_MANAGER_STATUS": 1.0,
    "MOUNT_STATUS": 5.0,
}


#: The horizontal velocity models of :class:`DynamicsConfig`.
VELOCITY_MODELS = ("first_order", "shaped", "pi")


@dataclass
class DynamicsConfig:
    """Multirotor model. The horizontal velocity response (``velocity_model``) is one of:

    - ``first_order``: the velocity approaches ``steady_speed_ratio`` x the command with
      ``velocity_time_constant_s`` (``braking_time_constant_s`` while slowing down), at most
      ``max_horizontal_accel_m_s2``; ``drag_per_s`` only sets the reported tilt.
    - ``shaped``, as ArduPilot's position controller flies a GUIDED velocity: a kinematic path approaches the
      command with an acceleration limited to ``max_horizontal_accel_m_s2`` whose rate of change is limited to
      ``velocity_shaping_jerk_m_s3``; within ``accel^2 / jerk`` m/s of error the path approaches linearly (time
      constant ``accel / jerk``), beyond it on a square-root (constant-deceleration) curve; the airframe follows
      the path with a first-order lag of ``velocity_time_constant_s`` (the time it takes to tilt). A slow ramp is
      then flown about ``accel / jerk`` + ``velocity_time_constant_s`` late, a large step takes about
      ``speed / accel``.
    - ``pi``, as PX4's offboard velocity control: a thrust acceleration ``P e + I integral(e) - D a`` of the
      velocity error ``e`` (``velocity_p_gain_per_s``, ``velocity_i_gain_per_s2``; PX4 MPC_XY_VEL_P_ACC, _I_ACC) and
      of the vehicle's acceleration ``a`` (``velocity_d_gain_s``; MPC_XY_VEL_D_ACC), at most
      ``max_horizontal_accel_m_s2`` (the tilt limit), reached with the airframe lag ``velocity_time_constant_s``,
      against the drag ``drag_per_s x v``. The drag makes the vehicle fly below its command until the integral
      catches up, and the integral, wound up against the drag, makes it brake slowly.
    """

    velocity_model: str = "first_order"
    velocity_time_constant_s: float = 0.5
    #: Time constant while the commanded horizontal speed is below the current one (s; ``None``: the same as
    #: ``velocity_time_constant_s``; ``first_order`` only).
    braking_time_constant_s: float | None = None
    #: Time constant of the vertical velocity response (s): multirotors climb and stop climbing faster than they
    #: change horizontal speed (no tilt needed); ArduPilot SITL stops a take-off within 0.1 m of its height.
    vertical_velocity_time_constant_s: float = 0.5
    max_horizontal_accel_m_s2: float = 4.0
    max_vertical_accel_m_s2: float = 3.0
    yaw_rate_time_constant_s: float = 0.2
    max_horizontal_speed_m_s: float = 12.0
    max_vertical_speed_m_s: float = 4.0
    max_yaw_rate_rad_s: float = 3.0
    takeoff_speed_m_s: float = 1.5
    land_speed_m_s: float = 0.7
    default_takeoff_alt_m: float = 2.5
    #: Linear drag (1/s): at steady horizontal speed v the airframe holds a tilt of atan(drag_per_s * v / g)
    #: against it (``pi``: it also slows the vehicle).
    drag_per_s: float = 0.0
    #: Linear drag on the vertical speed (1/s): climbing at w m/s takes g + vertical_drag_per_s x w of vertical thrust,
    #: so the tilt that holds a horizontal speed is smaller while climbing (PX4 SIH's drag acts on all three axes;
    #: calibrate-mock's climbing cruise measures 0.57, a fit over its follow flights' tilt 0.55-0.7). The climb rate
    #: itself follows the command (the autopilot's vertical loop makes up the drag).
    vertical_drag_per_s: float = 0.0
    #: ``first_order``: the horizontal speed the vehicle settles at, as a fraction of the commanded one.
    steady_speed_ratio: float = 1.0
    #: ``shaped``: jerk limit of the path (m/s^3). ArduPilot: PSC_JERK_XY (default 5).
    velocity_shaping_jerk_m_s3: float = 5.0
    #: ``pi``: proportional gain, thrust acceleration per m/s of velocity error (1/s).
    velocity_p_gain_per_s: float = 1.8
    #: ``pi``: integral gain, thrust acceleration per m of integrated velocity error (1/s^2).
    velocity_i_gain_per_s2: float = 0.4
    #: ``pi``: derivative gain, thrust acceleration taken off per m/s^2 of the vehicle's own acceleration (s; PX4
    #: MPC_XY_VEL_D_ACC, default 0.2): it damps the loop and slows the rise.
    velocity_d_gain_s: float = 0.0

    def __post_init__(self) -> None:
        if self.velocity_model not in VELOCITY_MODELS:
            raise ValueError(f"dynamics.velocity_model {self.velocity_model!r}: choose one of "
                             f"{', '.join(VELOCITY_MODELS)}")



#: Dynamics that reproduce each autopilot's SITL build, measured by ``sglafollow calibrate-mock``
#: (docs/sitl.md): ArduPilot Copter 4.7 SITL (quad) and PX4 SITL with the SIH quadrotor.
CALIBRATED_DYNAMICS: dict[str, dict[str, float | str]] = {
    # ArduPilot: the shaped model with its own defaults (WPNAV_ACCEL 2.5 m/s^2, PSC_JERK_XY 5 m/s^3) and 0.12 s of
    # airframe lag: SITL 1.61 s rise, 2.27 s stop, 0.65 s behind a 1.5 m/s^2 ramp; this model 1.62, 2.32, 0.63.
    # (The first-order model that matched the step, 1.3 s, lagged the ramp by 1.2 s.)
    # Vertical drag: the climbing cruise holds 5.0 m/s at 11.0 deg where level takes 11.6 (0.41 1/s, as horizontal).
    "ardupilot": {"velocity_model": "shaped", "velocity_time_constant_s": 0.12, "max_horizontal_accel_m_s2": 2.5, "velocity_shaping_jerk_m_s3": 5.0,
                  "drag_per_s": 0.40, "vertical_drag_per_s": 0.41, "yaw_rate_time_constant_s": 0.3},
    # PX4 SIH: PX4's velocity loop (P e + I integral(e) - D a) against SIH's linear drag (SIH_KDV 1 N per m/s on its
    # 1 kg: 0.98 1/s measured). Fitted by calibrate-mock with three SIH follow flights (speed_changes, stop_and_go,
    # turns; the default scenario held out): of the models that agree with three SIH measurements of the step table,
    # the one that flies those flights' commands closest to SIH: P 2.2 1/s, I 0.3 1/s^2, D 0.4 s, 0.2 s airframe lag
    # (effective gains: PX4's own MPC_XY_VEL_*_ACC are 1.8, 0.4, 0.2); speed rms 0.26 m/s over the flights, 0.23 on
    # two held-out default-scenario flights (the earlier P 1.6 / I 0.5 / D 0 / 0.1 s fit of the table alone: 0.28
    # and 0.36, flying 0.15-0.3 m/s faster than SIH). Vertical drag: the climbing cruise holds 4.8 m/s at 23.6 deg
    # where level 4.5 m/s takes 24.0 (0.57-0.59 1/s).
    "px4": {"velocity_model": "pi", "velocity_time_constant_s": 0.2, "max_horizontal_accel_m_s2": 9.81,
            "velocity_p_gain_per_s": 2.2, "velocity_i_gain_per_s2": 0.3, "velocity_d_gain_s": 0.4, "drag_per_s": 0.98,
            "vertical_drag_per_s": 0.57, "yaw_rate_time_constant_s": 0.45},
}


def calibrated_dynamics(personality: str) -> "DynamicsConfig":
    """The :class:`DynamicsConfig` calibrated to ``personality``'s SITL (see :data:`CALIBRATED_DYNAMICS`)."""
    return DynamicsConfig(**CALIBRATED_DYNAMICS[personality])


@dataclass
class GimbalModelConfig:
    """Simulated gimbal. ``protocol``: ``v2`` (gimbal manager + DO_MOUNT_CONTROL), ``legacy`` (only
    DO_MOUNT_CONTROL and MOUNT_STATUS) or ``none``. Limits are angles relative to the vehicle body, radians."""

    protocol: str = "v2"
    #: Pitch held relative to the horizon (ArduPilot's servo mount, MNTn_TYPE 1, subtracts the vehicle's lean
    #: from its servo demand; brushless gimbal devices stabilise themselves): commanded pitch angles and rates
    #: are horizon-frame and the body-relative angle moves against the vehicle's lean. False: a tilt servo
    #: fixed to the body (commands and angles body-relative; the camera pitches with the vehicle).
    stabilised: bool = True
    pitch_min_rad: float = -math.pi / 2
    pitch_max_rad: float = math.radians(30.0)
    yaw_min_rad: float = -math.pi
    yaw_max_rad: float = math.pi
    max_rate_rad_s: float = math.radians(90.0)


@dataclass
class FaultConfig:
    """Faults to inject. Times are simulated seconds since start; ``None`` disables the fault."""

    packet_loss: float = 0.0
    latency_s: float = 0.0
    link_cut_at_s: float | None = None
    link_restore_at_s: float | None = None
    pilot_mode_change_at_s: float | None = None
    pilot_mode: str | None = None
    gps_loss_at_s: float | None = None
    gps_restore_at_s: float | None = None
    seed: int = 0


@dataclass
class MockConfig:
    """The mocked autopilot: personality, identity, listen URLs, rates, setpoint rules, faults."""

    personality: str = "ardupilot"
    listen: tuple[str, ...] = ("udpin:127.0.0.1:14550",)
    system_id: int = 1
    component_id: int = 1
    speedup: float = 1.0
    telemetry_rates_hz: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_TELEMETRY_RATES_HZ))
    home_lat_deg: float | None = None
    home_lon_deg: float | None = None
    home_alt_amsl_m: float | None = None
    guid_timeout_s: float = 3.0
    com_of_loss_t_s: float = 1.0
    com_obl_rc_act: int = 0
    start_armed_in_air_alt_m: float | None = None
    start_mode: str | None = None
    require_gps_to_arm: bool = True
    #: An RC transmitter or joystick is connected (PX4: the offboard-loss failsafe may enter a manual position
    #: mode only then; without it, like a SITL with no RC, it returns home).
    manual_control: bool = False
    signing_key: bytes | None = None
    accept_unsigned: bool = False
    #: The multirotor model; ``None``: the dynamics calibrated to the personality's SITL.
    dynamics: DynamicsConfig | None = None
    gimbal: GimbalModelConfig = field(default_factory=GimbalModelConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if self.personality not in PERSONALITIES:
            raise UserError(f"mock autopilot: personality {self.personality!r} must be one of {PERSONALITIES}")
        if self.dynamics is None:
            self.dynamics = calibrated_dynamics(self.personality)
        if isinstance(self.listen, str):
            self.listen = (self.listen,)
        if not self.listen:
            raise UserError("mock autopilot: listen must name at least one URL")
        for url in self.listen:
            if not isinstance(url, str) or not url.split(":", 1)[0] in ("udpin", "udpout", "udp", "tcpin", "tcp"):
                raise UserError(f"mock autopilot: listen URL {url!r} must start with udpin:, udpout:, tcpin: or tcp:")
        if not (isinstance(self.speedup, (int, float)) and math.isfinite(self.speedup) and 0 < self.speedup <= 100):
            raise UserError(f"mock autopilot: speedup {self.speedup!r} must be a number in (0, 100]")
        for name, rate in self.telemetry_rates_hz.items():
            if name not in DEFAULT_TELEMETRY_RATES_HZ or not isinstance(rate, (int, float)) or rate < 0:
                raise UserError(f"mock autopilot: telemetry_rates_hz.{name} = {rate!r}: unknown message or rate < 0")
        if self.gimbal.protocol not in ("v2", "legacy", "none"):
            raise UserError(f"mock autopilot: gimbal.protocol {self.gimbal.protocol!r} must be v2, legacy or none")
        if not 0.0 <= self.faults.packet_loss < 1.0:
            raise UserError(f"mock autopilot: faults.packet_loss {self.faults.packet_loss!r} must be in [0, 1)")
        if self.faults.latency_s < 0:
            raise UserError(f"mock autopilot: faults.latency_s {self.faults.latency_s!r} must be >= 0")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise UserError("mock autopilot: signing_key must be exactly 32 bytes")
