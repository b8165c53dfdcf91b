"""Kalman filter over the target box in image space, driven by real timestamps.

State ``[cx, cy, w, h, vcx, vcy, vw, vh]``: box centre and size in image pixels and their rates in
pixels/second. Constant-velocity model with white-acceleration process noise (so uncertainty grows
with the true elapsed time, whatever the frame rate); measurement ``[cx, cy, w, h]`` (pixels) with a
noise std of ``measurement_std_px / score``; a Mahalanobis gate rejects implausible jumps (a rejected
measurement is a miss). Without accepted measurements the filter coasts: it only predicts, and
reports the coast time (s) and its growing position std (px). Optionally the camera's own rotation
between frames (rad/s x dt) shifts the predicted centre through the intrinsics. From the second missed frame on
the rates decay with ``coast_velocity_tau_s`` (an image motion seen last does not go on for ever): the coasting
box moves at most about rate x tau further.

The prediction is bounded once the image size is known (from the intrinsics passed to :meth:`predict`):
the centre stays within the image plus ``prediction_margin_frac`` of its width/height on each side (the
centre rate pointing further out is zeroed there) and the size within ``[1 px, 2 x image]``, so a long
coast can never send the box (and every controller fed from it) thousands of pixels away.

Uses ``filterpy.kalman.KalmanFilter`` (2.0.0); measurements are column vectors of shape ``(4, 1)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from filterpy.kalman import KalmanFilter

from control.boxes import BoxXYWH, box_problem, cxcywh_to_xywh, xywh_to_cxcywh
from control.camera_model import CameraIntrinsics
from control.config import FilterConfig

_MIN_SIZE_PX = 1.0


@dataclass(frozen=True)
class FilterUpdate:
    """Outcome of offering one measurement to the filter.

    Attributes:
        accepted: the measurement updated the state.
        mahalanobis_sq: squared Mahalanobis distance of the innovation (``nan`` for a first box).
        reason: short text (``"accepted"``, ``"started"``, ``"gated: ..."``).
    """

    accepted: bool
    mahalanobis_sq: float
    reason: str


class BoxKalmanFilter:
    """Box filter in image pixels with variable ``dt`` (seconds), confidence-scaled noise, gating and coasting."""

    def __init__(self, config: FilterConfig | None = None) -> None:
        self.config = config or FilterConfig()
        self._kf = KalmanFilter(dim_x=8, dim_z=4)
        self._kf.H = np.hstack([np.eye(4), np.zeros((4, 4))])
        self._t_state_s: float | None = None
        self._t_last_update_s: float | None = None
        self._image_size: tuple[int, int] | None = None  # (width, height) px, from the last intrinsics

    # ------------------------------------------------------------------ state
    @property
    def initialized(self) -> bool:
        """True once a first box has started the filter."""
        return self._t_state_s is not None

    @property
    def time_s(self) -> float | None:
        """Timestamp (s) the state refers to."""
        return self._t_state_s

    @property
    def state(self) -> np.ndarray:
        """Copy of the state vector ``[cx, cy, w, h, vcx, vcy, vw, vh]`` (px, px/s)."""
        return self._kf.x[:, 0].copy()

    @property
    def covariance(self) -> np.ndarray:
        """Copy of the 8x8 state covariance (px^2, px^2/s^2)."""
        return self._kf.P.copy()

    @property
    def box_xywh(self) -> BoxXYWH:
        """Current estimate as ``(x, y, w, h)`` (top-left + size, pixels)."""
        self._require_started()
        return self._box_from_state(self._kf.x[:, 0])

    @property
    def velocity_px_s(self) -> tuple[float, float]:
        """Estimated centre velocity ``(vx, vy)`` in pixels/second (image x right, y down)."""
        self._require_started()
        return float(self._kf.x[4, 0]), float(self._kf.x[5, 0])

    @property
    def position_std_px(self) -> float:
        """Std of the centre estimate (pixels): ``sqrt((P_cx + P_cy) / 2)``; grows while coasting."""
        self._require_started()
        return math.sqrt(0.5 * (self._kf.P[0, 0] + self._kf.P[1, 1]))

    def coast_time_s(self, t_s: float | None = None) -> float:
        """Seconds since the last accepted measurement (at ``t_s``, default: the state's time)."""
        self._require_started()
        t = self._t_state_s if t_s is None else t_s
        return max(0.0, t - self._t_last_update_s)

    # ------------------------------------------------------------------ operations
    def reset(self) -> None:
        """Forget the target; the next box starts the filter again."""
        self._t_state_s = None
        self._t_last_update_s = None

    def start(self, t_s: float, box_xywh: Sequence[float], score: float = 1.0) -> FilterUpdate:
        """Start on a first box at time ``t_s`` (s): zero rates, rate std ``initial_velocity_std_px_s``."""
        self._check_box(box_xywh)
        cx, cy, w, h = xywh_to_cxcywh(box_xywh)
        self._kf.x = np.array([[cx], [cy], [w], [h], [0.0], [0.0], [0.0], [0.0]])
        r = self._measurement_std_px(score) ** 2
        v = self.config.initial_velocity_std_px_s ** 2
        self._kf.P = np.diag([r, r, r, r, v, v, v, v])
        self._t_state_s = float(t_s)
        self._t_last_update_s = float(t_s)
        return FilterUpdate(True, float("nan"), "started")

    def predict(
        self,
        t_s: float,
        camera_yaw_rate_rad_s: float = 0.0,
        camera_pitch_rate_rad_s: float = 0.0,
        intrinsics: CameraIntrinsics | None = None,
    ) -> None:
        """Advance the state to ``t_s`` (s). ``t_s`` earlier than the state's time raises ``ValueError``.

        With ``rotation_compensation`` and ``intrinsics``, the camera's rotation over the interval
        (``yaw`` right-positive and ``pitch`` up-positive rates, rad/s, times dt) shifts the predicted
        centre by the equivalent pixels.
        """
        self._require_started()
        dt = float(t_s) - self._t_state_s
        if not math.isfinite(dt) or dt < 0.0:
            raise ValueError(f"filter time must not go backwards: t_s={t_s} but the state is at {self._t_state_s}")
        if dt == 0.0:
            return
        self._kf.predict(F=self._transition_from_state(dt), Q=self._process_noise(dt))
        if self.config.rotation_compensation and intrinsics is not None:
            d_yaw, d_pitch = camera_yaw_rate_rad_s * dt, camera_pitch_rate_rad_s * dt
            if math.isfinite(d_yaw) and math.isfinite(d_pitch) and (d_yaw or d_pitch):
                u, v = intrinsics.rotate_pixel(self._kf.x[0, 0], self._kf.x[1, 0], d_yaw, d_pitch)
                self._kf.x[0, 0], self._kf.x[1, 0] = u, v
        if intrinsics is not None:
            self._image_size = (intrinsics.width_px, intrinsics.height_px)
        self._kf.x[:, 0] = self._bounded(self._kf.x[:, 0])
        self._t_state_s = float(t_s)

    def prediction_bounds(self) -> tuple[float, float, float, float] | None:
        """``(x_min, x_max, y_min, y_max)`` (pixels) the predicted centre is kept in, or ``None`` before the
        image size is known."""
        if self._image_size is None:
            return None
        w, h = self._image_size
        m = self.config.prediction_margin_frac
        return -m * w, (1.0 + m) * w, -m * h, (1.0 + m) * h

    def _bounded(self, x: np.ndarray) -> np.ndarray:
        """State ``x`` with the centre clamped to :meth:`prediction_bounds` (outward rate zeroed there) and the
        size clamped to ``[1 px, 2 x image]``."""
        x = x.copy()
        bounds = self.prediction_bounds()
        if bounds is None:
            x[2], x[3] = max(x[2], _MIN_SIZE_PX), max(x[3], _MIN_SIZE_PX)
            return x
        for i, (lo, hi) in enumerate((bounds[:2], bounds[2:])):
            if x[i] < lo:
                x[i] = lo
                x[i + 4] = max(x[i + 4], 0.0)
            elif x[i] > hi:
                x[i] = hi
                x[i + 4] = min(x[i + 4], 0.0)
        for i, limit in ((2, 2.0 * self._image_size[0]), (3, 2.0 * self._image_size[1])):
            if x[i] < _MIN_SIZE_PX:
                x[i], x[i + 4] = _MIN_SIZE_PX, max(x[i + 4], 0.0)
            elif x[i] > limit:
                x[i], x[i + 4] = limit, min(x[i + 4], 0.0)
        return x

    def mahalanobis_sq(self, box_xywh: Sequence[float], score: float = 1.0) -> float:
        """Squared Mahalanobis distance of a box against the current prediction (dimensionless)."""
        self._require_started()
        z = self._z(box_xywh)
        with np.errstate(over="ignore", invalid="ignore"):  # absurd boxes give inf/nan: rejected by the gate
            innovation = z - self._kf.H @ self._kf.x
            s = self._kf.H @ self._kf.P @ self._kf.H.T + self._r(score)
            d2 = float((innovation.T @ np.linalg.solve(s, innovation))[0, 0])
        return d2 if math.isfinite(d2) else math.inf

    def update(self, box_xywh: Sequence[float], score: float = 1.0, weak: bool = False) -> FilterUpdate:
        """Offer a measurement at the state's time (call :meth:`predict` first). Gated jumps are rejected.

        ``weak``: a low-score box (see ``StateMachineConfig.weak_min_score``): gated by
        ``weak_gate_mahalanobis_sq`` with a score-1 box's noise, then updated with its own score's noise."""
        self._require_started()
        self._check_box(box_xywh)
        if weak:
            d2 = self.mahalanobis_sq(box_xywh, 1.0)
            gate = self.config.weak_gate_mahalanobis_sq
        else:
            d2 = self.mahalanobis_sq(box_xywh, score)
            gate = self.config.gate_mahalanobis_sq
        if not d2 <= gate:
            return FilterUpdate(False, d2, f"gated: {'weak box, ' if weak else ''}jump of {math.sqrt(d2):.1f} sigma "
                                           f"(gate {math.sqrt(gate):.1f})")
        self._kf.update(self._z(box_xywh), R=self._r(score))
        self._t_last_update_s = self._t_state_s
        return FilterUpdate(True, d2, "accepted")

    def step(
        self,
        t_s: float,
        box_xywh: Sequence[float] | None,
        score: float = 1.0,
        camera_yaw_rate_rad_s: float = 0.0,
        camera_pitch_rate_rad_s: float = 0.0,
        intrinsics: CameraIntrinsics | None = None,
        weak: bool = False,
    ) -> FilterUpdate:
        """Predict to ``t_s`` then update with ``box_xywh`` (``None`` = a miss: predict only; ``weak``: see
        :meth:`update`).

        A box before the filter is started starts it (a weak one does not: nothing to gate it against).
        """
        if not self.initialized:
            if box_xywh is None or weak:
                return FilterUpdate(False, float("nan"), "not started")
            return self.start(t_s, box_xywh, score)
        self.predict(t_s, camera_yaw_rate_rad_s, camera_pitch_rate_rad_s, intrinsics)
        if box_xywh is None:
            return FilterUpdate(False, float("nan"), "no measurement")
        return self.update(box_xywh, score, weak)

    def predict_box(self, t_s: float) -> BoxXYWH:
        """The box ``(x, y, w, h)`` (pixels) predicted at ``t_s`` without changing the filter; the
        tracker's ``prior_box``. ``t_s`` before the state's time returns the current estimate."""
        self._require_started()
        dt = max(0.0, float(t_s) - self._t_state_s)
        return self._box_from_state(self._bounded((self._transition_from_state(dt) @ self._kf.x)[:, 0]))

    # ------------------------------------------------------------------ model
    def _transition_from_state(self, dt: float) -> np.ndarray:
        """The transition over ``dt`` (s) from the current state: decaying rates once the filter is coasting (the
        state is newer than the last accepted measurement), else constant velocity."""
        coasting = self._t_state_s > self._t_last_update_s
        return self._transition(dt, self.config.coast_velocity_tau_s if coasting else 0.0)

    @staticmethod
    def _transition(dt: float, tau_s: float = 0.0) -> np.ndarray:
        """Constant velocity over ``dt`` (s); with ``tau_s`` > 0 the rates decay as ``exp(-dt / tau_s)`` and the
        position moves by their integral ``tau_s (1 - exp(-dt / tau_s))`` (coasting)."""
        f = np.eye(8)
        if tau_s > 0.0:
            decay = math.exp(-dt / tau_s)
            f[:4, 4:] = np.eye(4) * tau_s * (1.0 - decay)
            f[4:, 4:] = np.eye(4) * decay
        else:
            f[:4, 4:] = np.eye(4) * dt
        return f

    def _process_noise(self, dt: float) -> np.ndarray:
        """Continuous white-acceleration noise integrated over ``dt`` per axis (px^2, px^2/s, px^2/s^2)."""
        q = np.zeros((8, 8))
        for i, std in enumerate([self.config.center_accel_std_px_s2] * 2 + [self.config.size_accel_std_px_s2] * 2):
            a = std * std
            q[i, i] = a * dt ** 3 / 3.0
            q[i, i + 4] = q[i + 4, i] = a * dt ** 2 / 2.0
            q[i + 4, i + 4] = a * dt
        return q

    def _measurement_std_px(self, score: float) -> float:
        s = score if math.isfinite(score) else 0.0
        return self.config.measurement_std_px / min(1.0, max(s, self.config.score_floor))

    def _r(self, score: float) -> np.ndarray:
        return np.eye(4) * self._measurement_std_px(score) ** 2

    @staticmethod
    def _z(box_xywh: Sequence[float]) -> np.ndarray:
        return np.array(xywh_to_cxcywh(box_xywh), dtype=float).reshape(4, 1)

    @staticmethod
    def _box_from_state(x: np.ndarray) -> BoxXYWH:
        return cxcywh_to_xywh((x[0], x[1], max(x[2], _MIN_SIZE_PX), max(x[3], _MIN_SIZE_PX)))

    @staticmethod
    def _check_box(box_xywh: Sequence[float]) -> None:
        problem = box_problem(box_xywh)
        if problem is not None:
            raise ValueError(problem)

    def _require_started(self) -> None:
        if self._t_state_s is None:
            raise RuntimeError("the box filter has no target yet: call start() or step() with a box first")
