"""Calibrate the mocked autopilot against a real one: the same command sequence to both, responses compared.

:func:`measure` flies one sequence through the product's own link (:class:`app.mavlink.link.AutopilotLink`) on
a vehicle standing on the ground, in real time, and measures (units in the names):

1. refusal: a take-off while disarmed (both autopilots refuse it);
2. take-off to ``height_m``: time to 90 % of the height, overshoot;
3. a forward body-velocity step to ``step_speed_m_s``: 63 % rise time, steady speed, steady nose-down tilt (the
   airframe's drag: ``drag_per_s = g tan(tilt) / v``), peak tilt; then the step back to 0: time to stop, peak
   nose-up tilt;
   then a forward velocity ramp at ``ramp_accel_m_s2`` up to ``step_speed_m_s``: how late the flown speed passes
   half the ramp's speed (the lag a steadily accelerating target costs; a first-order autopilot lags by its rise
   time, ArduPilot's jerk-limited path by about ``accel / jerk`` + its tracking lag, which one step cannot tell);
   then, at that speed, a climb at ``climb_rate_m_s``: the tilt that holds the speed while climbing (smaller than
   level when a vertical drag takes more vertical thrust: ``vertical_drag_per_s``);
4. a yaw-rate step to ``yaw_rate_deg_s``: 63 % rise time, steady rate;
5. with a gimbal: a pitch angle step from the start angle: time to within 2 deg;
6. setpoint loss at speed: time until the vehicle has stopped (< 0.5 m/s) after the last setpoint, and the mode
   5 s later (ArduPilot stops after GUID_TIMEOUT and stays in GUIDED; PX4 leaves OFFBOARD after COM_OF_LOSS_T).

:func:`compare` puts two measurements side by side with a tolerance per quantity; :func:`mock_dynamics_from`
turns a real autopilot's measurement into the mock's :class:`~sim_replay.mock_autopilot.DynamicsConfig` values
and the framing guard's ``velocity_response_s`` / ``drag_per_s`` and the follow loop's
``target_accel_feedforward_s``. ``sglafollow calibrate-mock`` runs it all.
"""
from __future__ import annotations

import math
import statistics
import time
from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING, Callable, Optional, Sequence

from app.mavlink.errors import CommandRejected, LinkError
from app.mavlink.link import AutopilotLink
from app.mavlink.modes import AutopilotKind
from sim_replay.flights.simulation_commands import SimulationCommands, retry_refused

if TYPE_CHECKING:
    from sim_replay.flights.flight_speed_replay import RecordedFlight

GRAVITY_M_S2 = 9.80665
#: Sample period of the measured responses (s).
SAMPLE_S = 0.05


@dataclass
class CalibrationPlan:
    """The command sequence (SI units; angles in degrees as named)."""

    height_m: float = 20.0
    step_speed_m_s: float = 5.0
    step_hold_s: float = 10.0
    stop_hold_s: float = 6.0
    ramp_accel_m_s2: float = 1.5
    climb_rate_m_s: float = 1.5
    climb_hold_s: float = 6.0
    yaw_rate_deg_s: float = 30.0
    yaw_hold_s: float = 4.0
    gimbal_start_deg: float = -45.0
    gimbal_step_deg: float = -20.0
    loss_speed_m_s: float = 4.0
    loss_watch_s: float = 8.0


@dataclass
class Measurement:
    """What one autopilot did (``None``: not measured, e.g. no gimbal). Times in s, speeds m/s, angles deg."""

    autopilot: str = ""
    takeoff_disarmed_refused: Optional[bool] = None
    takeoff_time_s: Optional[float] = None
    takeoff_overshoot_m: Optional[float] = None
    velocity_rise_s: Optional[float] = None
    velocity_steady_m_s: Optional[float] = None
    cruise_tilt_deg: Optional[float] = None
    peak_tilt_deg: Optional[float] = None
    stop_time_s: Optional[float] = None
    peak_brake_tilt_deg: Optional[float] = None
    ramp_lag_s: Optional[float] = None
    climb_speed_m_s: Optional[float] = None
    climb_rate_measured_m_s: Optional[float] = None
    climb_tilt_deg: Optional[float] = None
    yaw_rise_s: Optional[float] = None
    yaw_steady_deg_s: Optional[float] = None
    gimbal_step_s: Optional[float] = None
    loss_stop_s: Optional[float] = None
    loss_mode: Optional[str] = None
    notes: list[str] = field(default_factory=list)

    @property
    def drag_per_s(self) -> Optional[float]:
        """Linear drag (1/s) from the steady tilt at the steady speed."""
        if self.cruise_tilt_deg is None or not self.velocity_steady_m_s:
            return None
        return GRAVITY_M_S2 * math.tan(math.radians(self.cruise_tilt_deg)) / self.velocity_steady_m_s

    @property
    def vertical_drag_per_s(self) -> Optional[float]:
        """Linear drag on the vertical speed (1/s), from the smaller tilt that holds the cruise speed while climbing:
        level, ``g tan(cruise tilt) = drag x v``; climbing at ``w``, ``(g + k w) tan(climb tilt) = drag x v_climb``."""
        drag = self.drag_per_s
        if (drag is None or self.climb_tilt_deg is None or self.climb_speed_m_s is None
                or not self.climb_rate_measured_m_s or self.climb_rate_measured_m_s < 0.3
                or self.climb_tilt_deg <= 1.0):
            return None
        up = drag * self.climb_speed_m_s / math.tan(math.radians(self.climb_tilt_deg))
        return (up - GRAVITY_M_S2) / self.climb_rate_measured_m_s

    def to_dict(self) -> dict:
        d = asdict(self)
        d["drag_per_s"] = self.drag_per_s
        d["vertical_drag_per_s"] = self.vertical_drag_per_s
        return d

    @classmethod
    def from_dict(cls, data: dict, where: str = "measurement") -> "Measurement":
        """The measurement :meth:`to_dict` wrote (``drag_per_s`` is derived, and ignored); ``ValueError`` naming
        ``where`` and the field for an unknown field or a value of the wrong type."""
        if not isinstance(data, dict):
            raise ValueError(f"{where}: not an object")
        kinds = {f.name: f for f in fields(cls)}
        values: dict = {}
        for key, value in data.items():
            if key in ("drag_per_s", "vertical_drag_per_s"):
                continue
            if key not in kinds:
                raise ValueError(f"{where}: unknown field {key!r}")
            if key == "autopilot" or key == "loss_mode":
                ok = isinstance(value, str) or (value is None and key == "loss_mode")
            elif key == "notes":
                ok = isinstance(value, list) and all(isinstance(n, str) for n in value)
            elif key == "takeoff_disarmed_refused":
                ok = value is None or isinstance(value, bool)
            else:
                ok = value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))
            if not ok:
                raise ValueError(f"{where}: field {key!r} is {value!r}, of the wrong type")
            values[key] = value
        return cls(**values)


#: Tolerances of :func:`compare`: (absolute, relative) — a pair agrees when within either.
TOLERANCES: dict[str, tuple[float, float]] = {
    "takeoff_time_s": (3.0, 0.3),
    "takeoff_overshoot_m": (1.0, 0.0),
    "velocity_rise_s": (0.3, 0.25),
    "velocity_steady_m_s": (0.3, 0.0),
    "cruise_tilt_deg": (2.0, 0.0),
    "peak_tilt_deg": (4.0, 0.2),
    "stop_time_s": (0.6, 0.25),
    "peak_brake_tilt_deg": (4.0, 0.2),
    "ramp_lag_s": (0.2, 0.25),
    "climb_tilt_deg": (2.0, 0.0),
    "yaw_rise_s": (0.2, 0.3),
    "yaw_steady_deg_s": (2.0, 0.0),
    "gimbal_step_s": (0.5, 0.3),
    "loss_stop_s": (1.0, 0.2),
}
#: Quantities that must be equal.
EXACT = ("takeoff_disarmed_refused", "loss_mode")


@dataclass(frozen=True)
class ComparisonRow:
    quantity: str
    mock: object
    real: object
    tolerance: str
    agrees: Optional[bool]  # None: not measured on one side


def compare(mock: Measurement, real: Measurement) -> list[ComparisonRow]:
    """One row per quantity: the mock's value, the real autopilot's, the tolerance and whether they agree."""
    rows = []
    for name in ("takeoff_disarmed_refused", *TOLERANCES, "loss_mode"):
        a, b = getattr(mock, name), getattr(real, name)
        if name in EXACT:
            rows.append(ComparisonRow(name, a, b, "equal", None if a is None or b is None else a == b))
            continue
        tol_abs, tol_rel = TOLERANCES[name]
        text = f"±{tol_abs:g}" + (f" or ±{tol_rel:.0%}" if tol_rel else "")
        agrees = None
        if a is not None and b is not None:
            agrees = abs(a - b) <= max(tol_abs, tol_rel * abs(b))
        rows.append(ComparisonRow(name, a, b, text, agrees))
    return rows


@dataclass(frozen=True)
class VelocityResponse:
    """What a velocity model does on the calibration's forward steps (see :func:`measure`): 63 % rise of the step
    (s), its speed over the step's last 2 s (m/s), its peak nose-down tilt (deg), time to stop from it (s), the peak
    nose-up tilt while stopping (deg), the lag behind the ramp (s)."""

    rise_s: float
    steady_m_s: float
    peak_tilt_deg: float
    stop_s: float
    peak_brake_tilt_deg: float
    ramp_lag_s: float


def simulate_velocity_response(dynamics: dict[str, float | str], plan: CalibrationPlan = CalibrationPlan(),
                               dt_s: float = 0.04) -> VelocityResponse:
    """Fly the calibration's step, stop and ramp on the mock's multirotor model with ``dynamics``
    (:class:`~sim_replay.mock_autopilot.config.DynamicsConfig` keys) and measure them as :func:`measure` does."""
    from sim_replay.mock_autopilot.config import DynamicsConfig
    from sim_replay.mock_autopilot.dynamics import MultirotorModel, VehicleState

    model = MultirotorModel(DynamicsConfig(**dynamics), VehicleState(position_ned_m=[0.0, 0.0, -plan.height_m],
                                                                      on_ground=False))

    def fly(duration_s: float, command: Callable[[float], float]) -> list[tuple[float, float, float]]:
        out, t = [], 0.0
        while t < duration_s:
            model.set_target((command(t), 0.0, 0.0), 0.0)
            model.step(dt_s, True)
            t += dt_s
            out.append((t, model.state.velocity_ned_m_s[0], -math.degrees(model.state.pitch_rad)))
        return out

    step = fly(plan.step_hold_s, lambda t: plan.step_speed_m_s)
    stop = fly(plan.stop_hold_s, lambda t: 0.0)
    fly(3.0, lambda t: 0.0)
    ramp = fly(_ramp_duration_s(plan), _ramp_command(plan))
    nan = math.nan
    rise = _rise_time([(t, v) for t, v, _ in step], plan.step_speed_m_s)
    steady = _tail_mean([(t, v) for t, v, _ in step], plan.step_hold_s - 2.0)
    stopped = next((t for t, v, _ in stop if abs(v) < 0.5), None)
    lag = _ramp_lag_s([(t, v) for t, v, _ in ramp], plan)
    return VelocityResponse(rise if rise is not None else nan, steady if steady is not None else nan,
                            max(p for _, _, p in step), stopped if stopped is not None else nan,
                            max(-p for _, _, p in stop), lag if lag is not None else nan)


#: Weights of the quantities :func:`fit_velocity_model` matches (on relative errors): the times and the speed
#: fully, the tilts (a consequence of the same model, measured less sharply) less.
_FIT_WEIGHTS = {"rise_s": 1.0, "steady_m_s": 1.0, "stop_s": 1.0, "ramp_lag_s": 1.0, "peak_tilt_deg": 0.3,
                "peak_brake_tilt_deg": 0.3}
_MEASURED = {"rise_s": "velocity_rise_s", "steady_m_s": "velocity_steady_m_s", "stop_s": "stop_time_s",
             "ramp_lag_s": "ramp_lag_s", "peak_tilt_deg": "peak_tilt_deg", "peak_brake_tilt_deg": "peak_brake_tilt_deg"}


def _agrees_with(response: VelocityResponse, real: Measurement) -> bool:
    """Whether a simulated ``response`` agrees with every quantity ``real`` measured, within :data:`TOLERANCES`."""
    for key, name in _MEASURED.items():
        want = getattr(real, name)
        if want is None or not math.isfinite(want):
            continue
        got = getattr(response, key)
        tol_abs, tol_rel = TOLERANCES[name]
        if not math.isfinite(got) or abs(got - want) > max(tol_abs, tol_rel * abs(want)):
            return False
    return True


def velocity_model_candidates() -> list[dict[str, float | str]]:
    """The velocity models :func:`fit_velocity_model` chooses from (DynamicsConfig keys, no drag): ``shaped``
    (acceleration 1.5-4.5 m/s^2, jerk 2-10 m/s^3, airframe lag 0.05-0.45 s) and ``pi`` (P 1.0-2.4 1/s, I 0.3-0.6
    1/s^2, D 0-0.4 s, airframe lag 0.1-0.3 s, 45 deg tilt limit)."""
    candidates: list[dict[str, float | str]] = []
    for accel in [1.5 + 0.25 * i for i in range(13)]:
        for jerk in (2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0):
            for tau in (0.05, 0.1, 0.2, 0.3, 0.45):
                candidates.append({"velocity_model": "shaped", "velocity_time_constant_s": tau,
                                   "max_horizontal_accel_m_s2": accel, "velocity_shaping_jerk_m_s3": jerk})
    for kp in (1.0, 1.4, 1.6, 1.8, 2.0, 2.2, 2.4):
        for ki in (0.3, 0.35, 0.4, 0.5, 0.6):
            for kd in (0.0, 0.2, 0.4):
                for tau in (0.1, 0.2, 0.3):
                    candidates.append({"velocity_model": "pi", "velocity_time_constant_s": tau,
                                       "max_horizontal_accel_m_s2": round(GRAVITY_M_S2, 2),
                                       "velocity_p_gain_per_s": kp, "velocity_i_gain_per_s2": ki,
                                       "velocity_d_gain_s": kd})
    return candidates


def fit_velocity_model(real: Measurement, plan: CalibrationPlan = CalibrationPlan(),
                       flights: Sequence["RecordedFlight"] = ()) -> Optional[dict[str, float | str]]:
    """The mock's horizontal velocity model (DynamicsConfig keys) closest to ``real``: the first-order model (time
    constant = the rise time, steady ratio = the steady speed's) or one of :func:`velocity_model_candidates`, all
    with the measured drag.

    Without ``flights``: the one with the least weighted sum of squared relative errors over rise, steady speed,
    stop, ramp lag and the two peak tilts. With ``flights`` (records of the same vehicle's follow flights, see
    :mod:`.flight_speed_replay`): of the models that agree with every measured quantity within
    :data:`TOLERANCES`, the one whose speeds, replaying the flights' commands, stay closest to the flown ones (least
    mean RMS); the least-error model when none agrees. None when the rise, the stop or the ramp lag was not
    measured."""
    required = (real.velocity_rise_s, real.stop_time_s, real.ramp_lag_s)
    if any(w is None or not math.isfinite(w) or w <= 0.0 for w in required):
        return None
    wanted = {k: float(v) for k, name in _MEASURED.items()
              if (v := getattr(real, name)) is not None and math.isfinite(v) and abs(v) > 1e-6}
    drag = real.drag_per_s if real.drag_per_s is not None and math.isfinite(real.drag_per_s) else 0.0

    def miss(response: VelocityResponse) -> float:
        total = 0.0
        for key, w in wanted.items():
            g = getattr(response, key)
            total += _FIT_WEIGHTS[key] * ((g - w) / w) ** 2 if math.isfinite(g) else 1e6
        return total

    first: dict[str, float | str] = {"velocity_model": "first_order",
                                     "velocity_time_constant_s": round(float(real.velocity_rise_s), 2)}
    if real.velocity_steady_m_s is not None and math.isfinite(real.velocity_steady_m_s):
        first["steady_speed_ratio"] = round(min(1.0, real.velocity_steady_m_s / plan.step_speed_m_s), 3)
    scored = []
    for candidate in [first, *velocity_model_candidates()]:
        response = simulate_velocity_response({**candidate, "drag_per_s": drag}, plan)
        scored.append((miss(response), candidate, response))
    best = min(scored, key=lambda s: s[0])[1]
    agreeing = [c for _, c, r in scored if _agrees_with(r, real)]
    if flights and agreeing:
        from sim_replay.flights.flight_speed_replay import replay_on_model

        def flight_rms(candidate: dict[str, float | str]) -> float:
            runs = [replay_on_model({**candidate, "drag_per_s": drag}, f) for f in flights]
            return sum(r.rms_m_s for r in runs) / len(runs)

        best = min(agreeing, key=flight_rms)
    return best


def mock_dynamics_from(real: Measurement, plan: CalibrationPlan = CalibrationPlan(),
                       velocity_estimate_lag_s: Optional[float] = None,
                       flights: Sequence["RecordedFlight"] = ()) -> dict[str, float | str]:
    """The mock's dynamics keys that reproduce ``real``, and the control keys that match it; only those measured.

    - the target-acceleration lead (``follow.target_accel_feedforward_s``): how late the vehicle flies a ramp (the
      ramp's lag; the rise time when the ramp was not flown) plus ``velocity_estimate_lag_s``, how late the follow
      loop's estimate of the target's velocity is (its ``follow.target_velocity_tau_s``; None: the default's);
    - the framing guard's model (``framing.velocity_response_s``, ``a = dv / it``): the same time. Following an
      accelerating target, the command runs ahead of the flown speed by about that much, and the guard has to
      predict the acceleration (the tilt) of that regime. The step's rise time (1.6 s on ArduPilot SITL, whose
      jerk-limited path answers any error above 1.25 m/s with its full 2.5 m/s^2) let ArduPilot tilt the target
      out of a fixed camera's view; half the ramp's lag starved it of speed and it fell behind (flown on the
      latency-faithful mock: in frame 92.8 % at 0.5 s, 100 % from 0.65 s, distance error least at 1.1-1.35 s);
    - with the ramp, the velocity model :func:`fit_velocity_model` finds (with ``flights``, the one that also flies
      those recorded flights' commands closest to the vehicle).
    """
    if velocity_estimate_lag_s is None:
        from control.config import FollowConfig
        velocity_estimate_lag_s = FollowConfig().target_velocity_tau_s
    out: dict[str, float | str] = {}
    ramp_measured = real.ramp_lag_s is not None and math.isfinite(real.ramp_lag_s)
    flown_late_s = max(0.0, real.ramp_lag_s) if ramp_measured else real.velocity_rise_s
    if flown_late_s is not None:
        out["framing.velocity_response_s"] = round(flown_late_s + velocity_estimate_lag_s, 2)
        out["follow.target_accel_feedforward_s"] = round(flown_late_s + velocity_estimate_lag_s, 2)
    fitted = fit_velocity_model(real, plan, flights)
    if fitted is None and real.velocity_rise_s is not None:  # no ramp: the first-order model of the step
        fitted = {"velocity_time_constant_s": round(real.velocity_rise_s, 2)}
    for key, value in (fitted or {}).items():
        out[f"dynamics.{key}"] = round(value, 3) if isinstance(value, float) else value
    if real.drag_per_s is not None:
        out["dynamics.drag_per_s"] = round(real.drag_per_s, 3)
        out["framing.drag_per_s"] = round(real.drag_per_s, 3)
    if real.vertical_drag_per_s is not None:
        vertical = round(max(0.0, real.vertical_drag_per_s), 3)
        out["dynamics.vertical_drag_per_s"] = vertical
        out["framing.vertical_drag_per_s"] = vertical
    if real.peak_tilt_deg is not None and out.get("dynamics.velocity_model", "first_order") == "first_order":
        out["dynamics.max_horizontal_accel_m_s2"] = round(GRAVITY_M_S2 * math.tan(math.radians(real.peak_tilt_deg)), 2)
    if real.yaw_rise_s is not None:
        out["dynamics.yaw_rate_time_constant_s"] = round(real.yaw_rise_s, 2)
    return out


def format_table(rows: list[ComparisonRow], mock_name: str = "mock", real_name: str = "SITL") -> str:
    """The comparison as a Markdown table."""
    def fmt(v: object) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.2f}"
        return str(v)
    lines = [f"| quantity | {mock_name} | {real_name} | tolerance | agrees |", "|---|---:|---:|---|---|"]
    for r in rows:
        verdict = "-" if r.agrees is None else ("yes" if r.agrees else "**no**")
        lines.append(f"| {r.quantity} | {fmt(r.mock)} | {fmt(r.real)} | {r.tolerance} | {verdict} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- measuring
def _forward_speed(link: AutopilotLink) -> float:
    t = link.telemetry
    if t.velocity_ned_m_s is None or t.yaw_rad is None:
        return math.nan
    vn, ve, _ = t.velocity_ned_m_s
    return vn * math.cos(t.yaw_rad) + ve * math.sin(t.yaw_rad)


def _hold(link: AutopilotLink, duration_s: float, vx: float | Callable[[float], float], yaw_rate: float,
          sample: Callable[[float], None], vz: float = 0.0) -> None:
    """Stream a body-velocity setpoint (forward ``vx`` m/s, or ``vx(t)`` for a changing one; down ``vz`` m/s;
    ``yaw_rate`` rad/s) for ``duration_s``, calling ``sample(t)`` every :data:`SAMPLE_S` with the time since the
    start (s)."""
    command = vx if callable(vx) else (lambda t: vx)
    t0 = time.monotonic()
    while True:
        t = time.monotonic() - t0
        if t >= duration_s:
            return
        if not link.send_velocity_body(command(t), 0.0, vz, yaw_rate):
            raise LinkError(f"setpoint refused: {link.can_command.reason}")
        sample(t)
        time.sleep(SAMPLE_S)


def _rise_time(samples: list[tuple[float, float]], target: float, fraction: float = 0.632) -> Optional[float]:
    for t, v in samples:
        if math.isfinite(v) and abs(v) >= fraction * abs(target):
            return t
    return None


def _ramp_command(plan: CalibrationPlan) -> Callable[[float], float]:
    """The ramp's forward speed command (m/s) at ``t`` s from its start."""
    return lambda t: min(plan.ramp_accel_m_s2 * t, plan.step_speed_m_s)


def _ramp_duration_s(plan: CalibrationPlan) -> float:
    """The ramp up to ``step_speed_m_s`` and 3 s held at it."""
    return plan.step_speed_m_s / plan.ramp_accel_m_s2 + 3.0


def _ramp_lag_s(samples: list[tuple[float, float]], plan: CalibrationPlan) -> Optional[float]:
    """How much later than the command the flown speed of ``samples`` ((t, m/s) from the ramp's start) passes half
    the ramp's final speed (s); None if it never does."""
    half = _rise_time(samples, plan.step_speed_m_s, 0.5)
    return half - 0.5 * plan.step_speed_m_s / plan.ramp_accel_m_s2 if half is not None else None


def _tail_mean(samples: list[tuple[float, float]], from_s: float) -> Optional[float]:
    vals = [v for t, v in samples if t >= from_s and math.isfinite(v)]
    return statistics.fmean(vals) if vals else None


def measure(link: AutopilotLink, plan: CalibrationPlan = CalibrationPlan(),
            log: Callable[[str], None] = lambda _: None) -> Measurement:
    """Fly ``plan`` on the vehicle behind ``link`` (on the ground, disarmed, ready to arm) and measure it.

    Simulation only: this arms and takes off. Raises :class:`LinkError` when a step cannot be flown.
    """
    kind = link.autopilot
    m = Measurement(autopilot=kind.value if kind is not None else "unknown")
    sim = SimulationCommands(link)
    if kind is AutopilotKind.ARDUPILOT:
        retry_refused(lambda: sim.set_mode("GUIDED"), 90.0, "GUIDED mode (ArduPilot needs a position estimate)")
    log("refusal: take-off while disarmed")
    try:
        sim.takeoff(plan.height_m)
        m.takeoff_disarmed_refused = False
    except CommandRejected as exc:
        m.takeoff_disarmed_refused = True
        m.notes.append(f"disarmed take-off: {exc.result_name}")
    log("take-off")
    sim.arm(retry_for_s=90.0)
    t0 = time.monotonic()
    sim.takeoff(plan.height_m)
    sim.wait_until(lambda t: (t.height_above_home_m or 0.0) > 0.9 * plan.height_m, 90.0)
    m.takeoff_time_s = time.monotonic() - t0
    peak = 0.0
    end = time.monotonic() + 6.0
    while time.monotonic() < end:
        peak = max(peak, link.telemetry.height_above_home_m or 0.0)
        time.sleep(SAMPLE_S)
    m.takeoff_overshoot_m = max(0.0, peak - plan.height_m)
    if kind is AutopilotKind.PX4:
        sim.enter_offboard()
    sim.wait_until(lambda t: link.can_command.ok, 20.0)

    log("forward velocity step")
    speed: list[tuple[float, float]] = []
    tilt: list[tuple[float, float]] = []

    def sample_motion(t: float) -> None:
        speed.append((t, _forward_speed(link)))
        p = link.telemetry.pitch_rad
        tilt.append((t, -math.degrees(p) if p is not None else math.nan))

    _hold(link, plan.step_hold_s, plan.step_speed_m_s, 0.0, sample_motion)
    m.velocity_rise_s = _rise_time(speed, plan.step_speed_m_s)
    m.velocity_steady_m_s = _tail_mean(speed, plan.step_hold_s - 2.0)
    m.cruise_tilt_deg = _tail_mean(tilt, plan.step_hold_s - 2.0)
    m.peak_tilt_deg = max((v for _, v in tilt if math.isfinite(v)), default=None)
    speed.clear(), tilt.clear()
    _hold(link, plan.stop_hold_s, 0.0, 0.0, sample_motion)
    stopped = [t for t, v in speed if math.isfinite(v) and abs(v) < 0.5]
    m.stop_time_s = stopped[0] if stopped else None
    m.peak_brake_tilt_deg = max((-v for _, v in tilt if math.isfinite(v)), default=None)

    log("forward velocity ramp")
    speed.clear(), tilt.clear()
    _hold(link, _ramp_duration_s(plan), _ramp_command(plan), 0.0, sample_motion)
    m.ramp_lag_s = _ramp_lag_s(speed, plan)

    log("climbing cruise")
    speed.clear(), tilt.clear()
    heights: list[tuple[float, float]] = []

    def sample_climb(t: float) -> None:
        sample_motion(t)
        h = link.telemetry.height_above_home_m
        heights.append((t, h if h is not None else math.nan))

    _hold(link, plan.climb_hold_s, plan.step_speed_m_s, 0.0, sample_climb, vz=-plan.climb_rate_m_s)
    tail = [(t, h) for t, h in heights if t >= plan.climb_hold_s - 2.0 and math.isfinite(h)]
    if len(tail) >= 2 and tail[-1][0] > tail[0][0]:
        m.climb_rate_measured_m_s = (tail[-1][1] - tail[0][1]) / (tail[-1][0] - tail[0][0])
        m.climb_speed_m_s = _tail_mean(speed, plan.climb_hold_s - 2.0)
        m.climb_tilt_deg = _tail_mean(tilt, plan.climb_hold_s - 2.0)
    _hold(link, plan.stop_hold_s, 0.0, 0.0, lambda t: None)

    log("yaw-rate step")
    rate = math.radians(plan.yaw_rate_deg_s)
    rates: list[tuple[float, float]] = []
    _hold(link, plan.yaw_hold_s, 0.0, rate,
          lambda t: rates.append((t, math.degrees(link.telemetry.yaw_rate_rad_s or math.nan))))
    m.yaw_rise_s = _rise_time(rates, plan.yaw_rate_deg_s)
    m.yaw_steady_deg_s = _tail_mean(rates, plan.yaw_hold_s - 1.5)
    _hold(link, 2.0, 0.0, 0.0, lambda t: None)

    if link.gimbal.present:
        log("gimbal pitch step")
        link.gimbal.set_angles(math.radians(plan.gimbal_start_deg), 0.0)
        _hold(link, 3.0, 0.0, 0.0, lambda t: None)  # hovering: PX4 leaves OFFBOARD without setpoints
        target = math.radians(plan.gimbal_step_deg)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10.0:
            if not link.send_velocity_body(0.0, 0.0, 0.0, 0.0):
                raise LinkError(f"setpoint refused: {link.can_command.reason}")
            link.gimbal.set_angles(target, 0.0)
            g = link.telemetry.gimbal_pitch_rad
            if g is not None and abs(g - target) < math.radians(2.0):
                m.gimbal_step_s = time.monotonic() - t0
                break
            time.sleep(SAMPLE_S)

    log("setpoint loss at speed")
    _hold(link, 5.0, plan.loss_speed_m_s, 0.0, lambda t: None)
    t_last = time.monotonic()
    stop_at = None
    while time.monotonic() - t_last < plan.loss_watch_s:
        v = _forward_speed(link)
        if stop_at is None and math.isfinite(v) and abs(v) < 0.5:
            stop_at = time.monotonic() - t_last
        time.sleep(SAMPLE_S)
    m.loss_stop_s = stop_at
    m.loss_mode = link.telemetry.mode
    return m

