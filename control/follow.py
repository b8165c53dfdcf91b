"""The follow logic in one call: :meth:`Follower.step` per camera frame.

Per step: validate inputs -> safety checks (pilot mode, link, camera, geofence) -> box filter
(predict with camera-rotation compensation, gated update) -> state machine -> controllers for the
state -> safety limits -> :class:`FollowStep` with the :class:`FollowCommand`. Pure logic: no I/O.

Commands by state: idle/aborted -> ``NONE`` (send nothing); acquiring -> ``HOLD``; following ->
``FOLLOW``; coasting -> ``FOLLOW`` on the filter's prediction with limits scaled down linearly to 0
over ``coast_timeout_s``; lost -> ``HOLD`` (optionally with a bounded yaw search). Any NaN/inf in the
inputs gives a ``HOLD`` with a reason, never a NaN setpoint.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Sequence

from control.box_filter import BoxKalmanFilter, FilterUpdate
from control.boxes import BoxXYWH, box_problem
from control.camera_model import CameraIntrinsics, wrap_angle_rad
from control.command import CommandMode, FollowCommand
from control.config import ControlConfig
from control.config_io import validate_config
from control.controllers import (
    DistanceEstimator,
    GimbalController,
    GimbalOutput,
    HeightController,
    SpeedController,
    TargetGeometry,
    YawRateController,
)
from control.framing import FramingBound, FramingHeight, framing_bound
from control.limits import SafetyLimits
from control.motion_estimates import (SpeedRatio, TargetMotion, TargetMotionEstimate, VehicleMotion,
                                      elevation_rate_rad_s, normal_accel_m_s2, speed_lead_m_s, tangential_accel_m_s2)
from control.search import YawSearch
from control.setpoint_shaping import JerkLimiter, LineOfSightFilter
from control.soft_start import EngageBlend, SoftStart
from control.state_machine import ACTIVE_STATES, FollowState, FollowStateMachine, Transition
from control.telemetry import VehicleTelemetry


@dataclass(frozen=True)
class FollowStep:
    """Everything one step produced.

    Attributes:
        t_s: the step's timestamp (s).
        state: state after the step.
        command: the (limited) command to send.
        transitions: state changes in this step (each with its reason).
        box_xywh: filtered box (pixels), ``None`` without a filter estimate.
        filter_update: what the filter did with this step's box (``None`` when no filter step ran).
        coast_time_s: seconds since the last accepted box scored track_min_score or more (0 while seen; weak boxes,
            see ``StateMachineConfig.weak_min_score``, do not reset it).
        position_std_px: filter centre std (pixels; grows while coasting), ``nan`` without estimate.
        geometry: target geometry used by the controllers, if any.
        limit_notes: what the safety limits changed.
    """

    t_s: float
    state: FollowState
    command: FollowCommand
    transitions: tuple[Transition, ...]
    box_xywh: BoxXYWH | None
    filter_update: FilterUpdate | None
    coast_time_s: float
    position_std_px: float
    geometry: TargetGeometry | None
    limit_notes: tuple[str, ...] = ()


#: During the engagement blend, a target moving faster than this (m/s) along the vehicle's forward or right axis
#: forbids a speed command against its motion on that axis.
ENGAGE_DIRECTION_MIN_M_S = 0.2


class Follower:
    """Box filter + state machine + controllers + limits behind one :meth:`step`."""

    def __init__(self, config: ControlConfig | None = None) -> None:
        self.config = validate_config(config or ControlConfig())
        cfg = self.config
        self.filter = BoxKalmanFilter(cfg.filter)
        #: Wall time of the last step's box-filter update (ms; 0 when the step did not reach the filter).
        self.last_filter_ms = 0.0
        self.state_machine = FollowStateMachine(cfg.state_machine)
        self.distance = DistanceEstimator(cfg)
        self.yaw = YawRateController(cfg)
        self.gimbal = GimbalController(cfg)
        self.speed = SpeedController(cfg)
        self.height = HeightController(cfg)
        self.limits = SafetyLimits(cfg.limits)
        self.soft_start = SoftStart(cfg.state_machine.soft_start_s)
        self.engage_blend = EngageBlend(cfg.state_machine.engage_blend_s)
        self.vehicle_motion = VehicleMotion()
        self.target_motion = TargetMotion(cfg.follow.target_velocity_tau_s, cfg.follow.target_accel_tau_s)
        #: The autopilot's flown / commanded forward speed (the approach limit's bound is on the flown speed).
        self.speed_ratio = SpeedRatio()
        self._last_forward_command_m_s = 0.0
        f, y = cfg.follow, cfg.yaw
        #: Jerk limiters of (vx, vy) and of the yaw rate; None when the jerk limit is 0 (off).
        self.speed_shapers = ((JerkLimiter(f.max_accel_m_s2, f.max_jerk_m_s3), JerkLimiter(f.max_accel_m_s2, f.max_jerk_m_s3))
                              if f.max_jerk_m_s3 > 0.0 else None)
        self.yaw_shaper = JerkLimiter(y.max_accel_rad_s2, y.max_jerk_rad_s3) if y.max_jerk_deg_s3 > 0.0 else None
        tau = cfg.gimbal.measurement_filter_tau_s
        #: Line-of-sight filters (elevation, azimuth) of the gimbal loop; None when off.
        self.gimbal_filters = (LineOfSightFilter(tau), LineOfSightFilter(tau)) if tau > 0.0 else None
        self._engage_distance_m: float | None = None
        self.last_target_motion: TargetMotionEstimate | None = None
        self.search = YawSearch(cfg.state_machine.search_max_angle_rad, cfg.state_machine.search_yaw_rate_rad_s,
                                cfg.yaw.max_accel_rad_s2)
        self._last_t_s: float | None = None
        self._last_telemetry: VehicleTelemetry | None = None
        self._last_bearing_rad = 0.0
        self._intrinsics_cache: tuple[tuple[int, int], CameraIntrinsics] | None = None
        self._pending: list[Transition] = []
        self._last_strong_s: float | None = None  # the last box accepted with score >= track_min_score (s)

        #: The fixed-camera framing guard's bound of the last step (None: no fixed camera, guard off, or a box
        #: taller than the allowed window).
        self.last_framing: FramingBound | None = None
        self._framing_prev_vx: float | None = None  # the guard's previous output (m/s); None after engaging
        #: Framing by height (fixed camera, ``framing.max_height_offset_m``): the follow height's offset.
        self.framing_height = FramingHeight(cfg.framing)

    # ------------------------------------------------------------------ camera mount
    @property
    def fixed_camera(self) -> bool:
        """True when the camera is fixed to the body (``camera.mount = "fixed"``): no gimbal commands, and the
        forward speed is bounded by the framing guard."""
        return self.config.camera.mount == "fixed"

    def use_fixed_camera(self) -> None:
        """Fly with a fixed camera at ``camera.fixed_pitch_deg`` from now on (the vehicle has no gimbal)."""
        if not self.fixed_camera:
            self.config = dataclasses.replace(self.config, camera=dataclasses.replace(self.config.camera, mount="fixed"))

    # ------------------------------------------------------------------ operator actions
    @property
    def state(self) -> FollowState:
        return self.state_machine.state

    def start(self, t_s: float) -> Transition:
        """Engage following (the tracker has just been started on a target): go to acquiring."""
        self.filter.reset()
        self.search.cancel()
        transition = self.state_machine.start(t_s)
        self._pending.append(transition)
        return transition

    def stop(self, t_s: float, reason: str = "follow stopped by operator") -> Transition | None:
        """Disengage to idle; the app stops sending setpoints."""
        transition = self.state_machine.stop(t_s, reason)
        if transition is not None:
            self._pending.append(transition)
        self.filter.reset()
        self.search.cancel()
        return transition

    def prior_box(self, t_s: float) -> BoxXYWH | None:
        """The filter's predicted box ``(x, y, w, h)`` (pixels) at ``t_s`` for the tracker's ``prior_box``."""
        if not self.filter.initialized or not math.isfinite(t_s):
            return None
        return self.filter.predict_box(t_s)

    # ------------------------------------------------------------------ the step
    def step(
        self,
        t_s: float,
        box_xywh: Sequence[float] | None,
        score: float,
        telemetry: VehicleTelemetry,
        image_size: tuple[int, int] | None = None,
        intrinsics: CameraIntrinsics | None = None,
    ) -> FollowStep:
        """One control step at time ``t_s`` (s).

        Args:
            box_xywh: the tracker's box ``(x, y, w, h)`` in pixels, or ``None`` when it has none.
            score: tracker confidence 0..1.
            telemetry: vehicle snapshot at ``t_s``.
            image_size: ``(width_px, height_px)``; used with ``camera.hfov_deg`` when ``intrinsics`` is None.
            intrinsics: camera intrinsics (pixels); preferred over ``image_size``.
        """
        transitions = self._pending
        self._pending = []
        self.last_filter_ms = 0.0
        time_problem = None
        if not isinstance(t_s, (int, float)) or not math.isfinite(t_s):
            time_problem = f"invalid timestamp {t_s!r}"
        elif self._last_t_s is not None and t_s < self._last_t_s:
            time_problem = f"timestamp went backwards ({t_s:.3f} s < {self._last_t_s:.3f} s)"
        if time_problem is not None:
            if self.state not in ACTIVE_STATES:
                return self._result(t_s, FollowCommand.no_command(f"{self.state.value}: {time_problem}"), transitions)
            return self._result(t_s, self._hold(time_problem, telemetry), transitions)
        dt = 0.0 if self._last_t_s is None else t_s - self._last_t_s
        previous_telemetry = self._last_telemetry
        self._last_t_s = t_s
        bad = telemetry.invalid_fields()
        self._last_telemetry = None if bad else telemetry

        abort_reason = self._abort_reason(telemetry, geofence=not bad)
        if abort_reason is not None:
            t = self.state_machine.abort(t_s, abort_reason)
            if t is not None:
                transitions.append(t)
                self.search.cancel()
        if self.state not in ACTIVE_STATES:
            reason = transitions[-1].reason if transitions else f"{self.state.value}: not commanding"
            return self._result(t_s, FollowCommand.no_command(reason), transitions)
        if bad:
            return self._result(t_s, self._hold("invalid telemetry: " + ", ".join(bad), None), transitions)
        self.vehicle_motion.update(t_s, telemetry)

        try:
            cam = self._intrinsics(image_size, intrinsics)
        except (ValueError, TypeError, IndexError) as exc:
            return self._result(t_s, self._hold(f"invalid camera: {exc}", telemetry), transitions)

        t_filter = time.perf_counter()
        update, seen, miss_reason = self._filter_step(t_s, box_xywh, score, telemetry, previous_telemetry, dt, cam)
        self.last_filter_ms = (time.perf_counter() - t_filter) * 1e3
        before = self.state
        sm_transition = self.state_machine.update(t_s, seen, score if math.isfinite(score) else 0.0, miss_reason)
        if sm_transition is not None:
            transitions.append(sm_transition)
            self._on_transition(t_s, before, sm_transition, telemetry)

        gap = dt > self.config.state_machine.max_step_gap_s
        if gap and self.state in (FollowState.FOLLOWING, FollowState.COASTING):
            self._engage_controllers(t_s, telemetry)

        command, geometry = self._command_for_state(t_s, dt if not gap else 0.0, telemetry, cam)
        if self.state is FollowState.LOST or (self.engage_blend.enabled and command.mode is CommandMode.FOLLOW):
            scale = 1.0  # the engagement blend replaces the limit ramp of the soft start
        else:
            scale = self.soft_start.scale(t_s)
        command, notes = self.limits.apply(command, telemetry, scale if command.valid else 1.0)
        self._last_forward_command_m_s = command.vx_body_m_s if command.mode is CommandMode.FOLLOW else 0.0
        if gap:
            notes.append(f"step gap {dt:.2f} s > {self.config.state_machine.max_step_gap_s:g} s: soft restart")
        fence = self.limits.geofence_breach(telemetry)
        if fence is not None and command.valid:
            command = self._hold(fence, telemetry)
        if not command.all_finite():  # defensive: never a NaN setpoint
            command = self._hold("non-finite command replaced by hold", telemetry)
        return self._result(t_s, command, transitions, update, geometry, notes)

    # ------------------------------------------------------------------ parts
    def _abort_reason(self, telemetry: VehicleTelemetry, geofence: bool) -> str | None:
        if not telemetry.pilot_mode_ok:
            return "pilot took over: flight mode no longer allows follow commands"
        if not telemetry.link_ok:
            return "link to the autopilot lost"
        if not telemetry.camera_ok:
            return "camera failure: no frames"
        if geofence and self.config.limits.geofence_action == "abort":
            return self.limits.geofence_breach(telemetry)
        return None

    def _intrinsics(self, image_size: tuple[int, int] | None, intrinsics: CameraIntrinsics | None) -> CameraIntrinsics:
        if intrinsics is not None:
            return intrinsics
        if image_size is None:
            raise ValueError("neither intrinsics nor image_size given")
        size = (int(image_size[0]), int(image_size[1]))
        if self._intrinsics_cache is None or self._intrinsics_cache[0] != size:
            cam = self.config.camera
            vfov = math.radians(cam.vfov_deg) if cam.vfov_deg > 0.0 else None
            self._intrinsics_cache = (size, CameraIntrinsics.from_fov(size[0], size[1], math.radians(cam.hfov_deg), vfov))
        return self._intrinsics_cache[1]

    def _filter_step(self, t_s: float, box_xywh: Sequence[float] | None, score: float, telemetry: VehicleTelemetry,
                     previous: VehicleTelemetry | None, dt: float,
                     cam: CameraIntrinsics) -> tuple[FilterUpdate, bool, str]:
        """Run the filter; returns (update, seen, miss_reason)."""
        problem = box_problem(box_xywh)
        if problem is None and not (isinstance(score, (int, float)) and math.isfinite(score)):
            problem = f"invalid score {score!r}"
        min_score = self.config.state_machine.track_min_score
        weak = False
        if problem is None and score < min_score:
            weak = self._weak_allowed(t_s, score)
            if not weak:
                problem = f"score {score:.2f} below {min_score:g}"
        measurement = None if problem is not None else tuple(float(v) for v in box_xywh)
        if self.state is FollowState.LOST and measurement is not None:
            self.filter.reset()  # a target seen after loss starts a fresh track
        yaw_rate = pitch_rate = 0.0
        if previous is not None and dt > 0.0:
            yaw_rate = wrap_angle_rad((telemetry.yaw_rad + telemetry.gimbal_yaw_rad)
                                      - (previous.yaw_rad + previous.gimbal_yaw_rad)) / dt
            pitch_rate = ((telemetry.pitch_rad + telemetry.gimbal_pitch_rad)
                          - (previous.pitch_rad + previous.gimbal_pitch_rad)) / dt
        update = self.filter.step(t_s, measurement, float(score) if measurement else 1.0, yaw_rate, pitch_rate, cam,
                                  weak)
        if update.accepted and not weak:
            self._last_strong_s = t_s
        if measurement is not None and not update.accepted:
            problem = update.reason
            if self.state is FollowState.ACQUIRING:  # while acquiring the tracker is the authority
                self.filter.start(t_s, measurement, float(score))
                self._last_strong_s = t_s
        if weak and update.accepted:
            # A weak box moves the filter (and with it the tracker's search region and the loops) but is no
            # sighting: the track coasts on it, slowing down, and is lost coast_timeout_s after its last strong box.
            return update, False, f"weak box (score {score:.2f} below {min_score:g}) followed within the gate"
        return update, update.accepted, problem or "target not seen"

    def coast_time_s(self, t_s: float | None = None) -> float:
        """Seconds since the last box scored ``track_min_score`` or more was accepted, at ``t_s`` (default: the
        filter's time); 0 before any. Weak boxes move the filter but do not reset this."""
        t = t_s if t_s is not None else self.filter.time_s
        if self._last_strong_s is None or t is None:
            return self.filter.coast_time_s(t_s)
        return max(0.0, t - self._last_strong_s)

    def _weak_allowed(self, t_s: float, score: float) -> bool:
        """Whether a box scored ``score`` (below ``track_min_score``) may be offered to the filter as a weak box:
        ``state_machine.weak_min_score`` on and reached, the track following or coasting, and its last box scored
        ``track_min_score`` or more no longer than ``weak_max_s`` ago."""
        sm = self.config.state_machine
        return (0.0 < sm.weak_min_score <= score and self.state in (FollowState.FOLLOWING, FollowState.COASTING)
                and self._last_strong_s is not None and t_s - self._last_strong_s <= sm.weak_max_s)

    def _on_transition(self, t_s: float, before: FollowState, transition: Transition, telemetry: VehicleTelemetry) -> None:
        to = transition.to_state
        if to is FollowState.FOLLOWING and before is FollowState.ACQUIRING:
            self.distance.engage(self.filter.box_xywh)
            self._engage_controllers(t_s, telemetry)
        elif to is FollowState.LOST:
            self.filter.reset()
            if self.config.state_machine.search_enabled:
                self.search.begin(telemetry.yaw_rad, self._last_bearing_rad)
        elif to is FollowState.ACQUIRING:
            self.search.cancel()

    def _engage_controllers(self, t_s: float, telemetry: VehicleTelemetry) -> None:
        for controller in (self.yaw, self.gimbal, self.speed, self.height):
            controller.reset()
        self.soft_start.engage(t_s)
        self.target_motion.reset()
        for los in self.gimbal_filters or ():
            los.reset()
        forward, right = self.vehicle_motion.body_velocity_m_s(telemetry.yaw_rad)
        yaw_rate = self.vehicle_motion.yaw_rate_rad_s
        start = (forward, right, 0.0, yaw_rate) if self.engage_blend.enabled else (0.0, 0.0, 0.0, 0.0)
        self.engage_blend.engage(t_s, start)
        self._engage_distance_m = None
        self._framing_prev_vx = None
        self.framing_height.reset()
        if self.speed_shapers is not None:
            self.speed_shapers[0].reset(start[0])
            self.speed_shapers[1].reset(start[1])
        if self.yaw_shaper is not None:
            self.yaw_shaper.reset(start[3])

    def _command_for_state(self, t_s: float, dt: float, telemetry: VehicleTelemetry,
                           cam: CameraIntrinsics) -> tuple[FollowCommand, TargetGeometry | None]:
        state = self.state
        if state is FollowState.LOST:
            rate = self.search.update(telemetry.yaw_rad, dt)
            reason = "lost: holding position" + (", yaw search" if rate else "")
            return self._hold(reason, telemetry, rate), None
        if state is FollowState.ACQUIRING:
            return self._hold("acquiring: holding position", telemetry), None
        # following or coasting
        scale = 1.0
        reason = "following"
        if state is FollowState.COASTING:
            coast = self.coast_time_s(t_s)
            scale = max(0.0, 1.0 - coast / self.config.state_machine.coast_timeout_s)
            reason = f"coasting {coast:.2f} s: slowing down"
        box = self.filter.box_xywh
        geometry = self.distance.estimate(box, cam, telemetry)
        self._last_bearing_rad = geometry.bearing_body_rad
        motion = self.target_motion.update(t_s, geometry.motion_forward_m, geometry.motion_right_m, telemetry)
        self.last_target_motion = motion
        f = self.config.follow
        ff_speed, ff_yaw, ff_pitch = (0.0, 0.0), 0.0, 0.0
        target_forward = None  # the approach limit's reference: the target's forward speed, led like the feed-forward
        # Feed-forward needs a metric ground offset: only the ground_plane estimate gives one (box_size's offset
        # scales with the slant range, whose rate is not the target's ground speed).
        ground_motion = motion if f.distance_source == "ground_plane" else None
        vehicle_forward_m_s = self.vehicle_motion.body_velocity_m_s(telemetry.yaw_rad)[0]
        # The autopilot's flown / commanded speed: the feed-forward and the approach limit ask for flown speeds.
        ratio = self.speed_ratio.update(t_s, self._last_forward_command_m_s, vehicle_forward_m_s)
        if ground_motion is not None:
            k = f.target_velocity_feedforward * scale / ratio
            tvf, tvr = ground_motion.velocity_body_m_s
            lead_f, lead_r = speed_lead_m_s(ground_motion.velocity_body_m_s, ground_motion.acceleration_body_m_s2,
                                            f.target_accel_feedforward_s)
            ff_speed = (k * (tvf + lead_f), k * (tvr + lead_r))
            target_forward = tvf + lead_f
            ff_yaw = self.config.yaw.target_motion_feedforward * scale * ground_motion.line_of_sight_rate_rad_s
            if geometry.distance_m is not None:
                ff_pitch = self.config.gimbal.target_motion_feedforward * scale * elevation_rate_rad_s(
                    telemetry.height_agl_m, geometry.distance_m, self.vehicle_motion.climb_rate_m_s,
                    ground_motion.range_rate_m_s)
        weight = self.engage_blend.weight(t_s)
        desired = None
        if weight < 1.0 and geometry.distance_m is not None:
            if self._engage_distance_m is None:
                self._engage_distance_m = geometry.distance_m
            # bumpless engagement: the follow distance moves from the engagement distance to the desired one
            desired = self._engage_distance_m + weight * (f.desired_distance_m - self._engage_distance_m)
        yaw_rate = self.yaw.update(geometry.bearing_body_rad, dt, scale, ff_yaw)
        # While blending, the gimbal's and the distance loop's own limits ramp with the weight (as the soft start's
        # did), so the distance integrator does not wind up on an output the blend holds back.
        blend_scale = scale * (weight if self.engage_blend.enabled else 1.0)
        if self.fixed_camera:
            gimbal = GimbalOutput(0.0, 0.0, telemetry.gimbal_pitch_rad, telemetry.gimbal_yaw_rad)
        else:
            azimuth, elevation = self._gimbal_angles(geometry, telemetry, dt)
            gimbal = self.gimbal.update(azimuth, elevation, telemetry.gimbal_pitch_rad, telemetry.gimbal_yaw_rad, dt,
                                        blend_scale, ff_pitch)
        vx, vy = self.speed.update(geometry, dt, blend_scale, ff_speed, desired, target_forward, ratio)
        framing = self.fixed_camera and self.config.framing.enabled
        # the tilt budget of the target's box now (fixed camera), for the forward speed and the height offset
        self.last_framing = (framing_bound(self.config.framing, box, cam, telemetry.pitch_rad, vehicle_forward_m_s,
                                           self.vehicle_motion.climb_rate_m_s)
                             if framing else None)
        offset = self.framing_height.update(self.last_framing, dt) if framing else 0.0
        vz = self.height.update(telemetry.height_agl_m, dt, scale, offset)
        if weight < 1.0:
            vx, vy, vz, yaw_rate = self._engage_shape(t_s, motion, (vx, vy, vz, yaw_rate))
        if self.speed_shapers is not None:  # the shaped command never exceeds the (coasting-scaled) limit
            self._schedule_speed_shaping(ground_motion)
            limit = self.speed.forward_pid.output_limit * scale
            vx = self.speed_shapers[0].update(vx, dt)
            vy = self.speed_shapers[1].update(vy, dt)
            speed = math.hypot(vx, vy)
            if speed > limit:
                vx = self.speed_shapers[0].bound(abs(vx) * limit / speed)
                vy = self.speed_shapers[1].bound(abs(vy) * limit / speed)
        if self.yaw_shaper is not None:
            yaw_rate = self.yaw_shaper.update(yaw_rate, dt)
            yaw_rate = self.yaw_shaper.bound(self.yaw.pid.output_limit * scale)
        if framing:
            vx, note = self._frame_guard(vx, self.last_framing, self.speed.forward_pid.output_limit * scale)
            if note:
                reason += f" ({note})"
        if geometry.note:
            reason += f" ({geometry.note}; no forward speed)"
        gimbal_mode = self._gimbal_mode()
        return FollowCommand(
            CommandMode.FOLLOW, vx, vy, vz, yaw_rate, gimbal_mode,
            gimbal.pitch_rate_rad_s, gimbal.yaw_rate_rad_s, gimbal.pitch_rad, gimbal.yaw_rad, reason,
        ), geometry

    def _gimbal_mode(self) -> str:
        """The gimbal command kind the controllers produce: ``none`` with a fixed camera or no gimbal axis."""
        g = self.config.gimbal
        return g.mode if (g.pitch_enabled or g.yaw_enabled) and not self.fixed_camera else "none"

    def manoeuvre_weight(self, motion: TargetMotionEstimate | None) -> float:
        """How far (0..1) the target manoeuvres for the speed command's shaping: the larger of two weights, each
        0 below its threshold, 1 from twice it and linear between: the estimated tangential ground acceleration
        (speeding up or braking) against ``follow.manoeuvre_threshold_m_s2``, and the normal one (turning)
        against ``follow.manoeuvre_turn_threshold_m_s2`` (where set, > 0); 0 without a ground-motion estimate."""
        if motion is None:
            return 0.0
        f = self.config.follow
        velocity, accel = motion.velocity_body_m_s, motion.acceleration_body_m_s2
        thr = f.manoeuvre_threshold_m_s2
        weight = (abs(tangential_accel_m_s2(velocity, accel)) - thr) / thr
        turn = f.manoeuvre_turn_threshold_m_s2
        if turn > 0.0:
            weight = max(weight, (normal_accel_m_s2(velocity, accel) - turn) / turn)
        return min(1.0, max(0.0, weight))

    def _schedule_speed_shaping(self, motion: TargetMotionEstimate | None) -> None:
        """Set the speed shapers' slew and jerk limits for this step: ``follow.max_accel_m_s2`` /
        ``max_jerk_m_s3`` behind a steady target, moving to ``manoeuvre_accel_m_s2`` / ``manoeuvre_jerk_m_s3``
        (where set, > 0) as :meth:`manoeuvre_weight` rises."""
        f = self.config.follow
        w = self.manoeuvre_weight(motion)
        rate, jerk = f.max_accel_m_s2, f.max_jerk_m_s3
        if f.manoeuvre_accel_m_s2 > 0.0:
            rate += w * (f.manoeuvre_accel_m_s2 - f.max_accel_m_s2)
        if f.manoeuvre_jerk_m_s3 > 0.0:
            jerk += w * (f.manoeuvre_jerk_m_s3 - f.max_jerk_m_s3)
        for shaper in self.speed_shapers or ():
            shaper.max_rate, shaper.max_jerk = rate, jerk

    def _frame_guard(self, vx: float, bound: FramingBound | None, limit: float) -> tuple[float, str]:
        """Fixed camera: ``vx`` (m/s) within the framing ``bound`` and the speed limit ``limit`` (m/s); a note when
        the bound acted."""
        if bound is None:
            self._framing_prev_vx = vx
            return vx, ""
        lo, hi = bound.min_m_s, bound.max_m_s
        if self._framing_prev_vx is not None:
            # Hold, never ratchet: an autopilot that flies a little below its command (PX4 against drag) would
            # otherwise see its speed bound fall every frame with its measured speed.
            lo, hi = min(lo, self._framing_prev_vx), max(hi, self._framing_prev_vx)
        guarded = min(max(vx, lo, -limit), hi, limit)
        self._framing_prev_vx = guarded
        if abs(guarded - vx) < 0.05:
            return guarded, ""
        return guarded, f"framing: forward speed {vx:.1f} -> {guarded:.1f} m/s keeps the target in frame"

    def _gimbal_angles(self, geometry: TargetGeometry, telemetry: VehicleTelemetry, dt: float) -> tuple[float, float]:
        """The target's ``(azimuth, elevation)`` in the image (rad) for the gimbal loop: as measured, or with
        ``gimbal.measurement_filter_tau_s`` through the line-of-sight filters. The filters run on the
        line-of-sight angles (camera attitude + angle in the image, so the camera's own motion, known from
        telemetry, is not smoothed and adds no lag) and give back the angles relative to the current camera."""
        if self.gimbal_filters is None:
            return geometry.azimuth_rad, geometry.elevation_rad
        camera_pitch = telemetry.pitch_rad + telemetry.gimbal_pitch_rad  # up positive
        camera_yaw = telemetry.yaw_rad + telemetry.gimbal_yaw_rad
        el_filter, az_filter = self.gimbal_filters
        los_up = el_filter.update(camera_pitch - geometry.elevation_rad, dt)
        los_right = az_filter.update(camera_yaw + geometry.azimuth_rad, dt)
        return wrap_angle_rad(los_right - camera_yaw), camera_pitch - los_up

    def _engage_shape(self, t_s: float, motion: TargetMotionEstimate | None,
                      values: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        """During the engagement blend: no forward/right command against the target's estimated motion (when
        the target moves faster than :data:`ENGAGE_DIRECTION_MIN_M_S` along that axis), no backing off unless the
        target comes towards the vehicle (the distance estimate may be biased; backing off from a target that
        drives away is the transient users hate), then the blend from the vehicle's own motion
        (:class:`control.soft_start.EngageBlend`). After the blend the distance loop is in full charge."""
        vx, vy, vz, yaw_rate = values
        if self.engage_blend.enabled:
            tf, tr = motion.velocity_body_m_s if motion is not None else (0.0, 0.0)
            if abs(tf) > ENGAGE_DIRECTION_MIN_M_S and vx * tf < 0.0:
                vx = 0.0
            if vx < 0.0 and not tf < -ENGAGE_DIRECTION_MIN_M_S:
                vx = 0.0  # no backing off at engagement unless the target comes towards the vehicle
            if abs(tr) > ENGAGE_DIRECTION_MIN_M_S and vy * tr < 0.0:
                vy = 0.0
        return self.engage_blend.blend(t_s, (vx, vy, vz, yaw_rate))

    def _hold(self, reason: str, telemetry: VehicleTelemetry | None, yaw_rate_rad_s: float = 0.0) -> FollowCommand:
        gimbal = self._gimbal_mode() != "none"
        if telemetry is None or not isinstance(telemetry, VehicleTelemetry) or telemetry.invalid_fields() or not gimbal:
            return FollowCommand.hold_command(reason, yaw_rate_rad_s=yaw_rate_rad_s)
        hold = FollowCommand.hold_command(reason, telemetry.gimbal_pitch_rad, telemetry.gimbal_yaw_rad, yaw_rate_rad_s)
        hold = self.limits.apply(hold, telemetry)[0]
        if self.config.gimbal.mode == "rate" and hold.gimbal_mode == "angle":
            # Rate-controlled gimbal: hold = stop where it is (zero rates). Re-sending the reported angle as a
            # target would drift wherever the reported and commanded frames differ (e.g. a servo mount that
            # reports body-frame angles but takes earth-frame targets) and would never stop a rate in flight.
            hold = dataclasses.replace(hold, gimbal_mode="rate", gimbal_pitch_rate_rad_s=0.0, gimbal_yaw_rate_rad_s=0.0)
        return hold

    def _result(self, t_s: float, command: FollowCommand, transitions: list[Transition],
                update: FilterUpdate | None = None, geometry: TargetGeometry | None = None,
                notes: Sequence[str] = ()) -> FollowStep:
        started = self.filter.initialized
        return FollowStep(
            t_s=t_s,
            state=self.state,
            command=command,
            transitions=tuple(transitions),
            box_xywh=self.filter.box_xywh if started else None,
            filter_update=update,
            coast_time_s=self.coast_time_s() if started else 0.0,
            position_std_px=self.filter.position_std_px if started else float("nan"),
            geometry=geometry,
            limit_notes=tuple(notes),
        )
