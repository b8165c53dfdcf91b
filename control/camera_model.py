"""Pinhole camera model and the frame rotations between camera, gimbal, vehicle body and world.

Frames (all right-handed):

- image: pixel ``(u, v)``, origin top-left, ``u`` right, ``v`` down (pixels).
- camera: ``x`` right, ``y`` down, ``z`` forward along the optical axis.
- body: FRD (forward, right, down) of the vehicle.
- world: NED (north, east, down), relative to home.

Angles are radians. Gimbal pitch is relative to the body, positive nose-up (``-pi/2`` looks straight
down); gimbal yaw is relative to the body, positive to the right. Vehicle attitude is roll, pitch, yaw
(ZYX Euler, yaw clockwise from north seen from above).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Rotation taking camera-frame vectors (x right, y down, z forward) to a gimbal FRD frame.
_FRD_FROM_CAMERA = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels (no distortion).

    Attributes:
        width_px, height_px: image size (pixels).
        fx_px, fy_px: focal lengths (pixels).
        cx_px, cy_px: principal point (pixels, from the top-left corner).
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    def __post_init__(self) -> None:
        values = (self.width_px, self.height_px, self.fx_px, self.fy_px, self.cx_px, self.cy_px)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"camera intrinsics must be finite, got {self}")
        if self.width_px <= 0 or self.height_px <= 0 or self.fx_px <= 0 or self.fy_px <= 0:
            raise ValueError(f"camera intrinsics need positive image size and focal lengths, got {self}")

    @classmethod
    def from_fov(cls, width_px: int, height_px: int, hfov_rad: float, vfov_rad: float | None = None) -> "CameraIntrinsics":
        """Intrinsics from image size and horizontal (and optionally vertical) field of view (radians).

        Without ``vfov_rad`` the pixels are square (``fy = fx``). The principal point is the image centre.
        """
        if not 0.0 < hfov_rad < math.pi:
            raise ValueError(f"hfov_rad must be in (0, pi), got {hfov_rad}")
        fx = (width_px / 2.0) / math.tan(hfov_rad / 2.0)
        if vfov_rad is None or vfov_rad == 0.0:
            fy = fx
        elif 0.0 < vfov_rad < math.pi:
            fy = (height_px / 2.0) / math.tan(vfov_rad / 2.0)
        else:
            raise ValueError(f"vfov_rad must be in (0, pi), got {vfov_rad}")
        return cls(int(width_px), int(height_px), fx, fy, width_px / 2.0, height_px / 2.0)

    def pixel_to_angles(self, u_px: float, v_px: float) -> tuple[float, float]:
        """Angular offset of pixel ``(u, v)`` from the optical axis, radians.

        Returns ``(azimuth_rad, elevation_rad)``: azimuth positive when the pixel is right of the
        principal point (``atan((u - cx) / fx)``), elevation positive when it is *below* it
        (``atan((v - cy) / fy)``), i.e. both follow the camera axes x right, y down.
        """
        return math.atan((u_px - self.cx_px) / self.fx_px), math.atan((v_px - self.cy_px) / self.fy_px)

    def angles_to_pixel(self, azimuth_rad: float, elevation_rad: float) -> tuple[float, float]:
        """Inverse of :meth:`pixel_to_angles` (pixels)."""
        return self.cx_px + self.fx_px * math.tan(azimuth_rad), self.cy_px + self.fy_px * math.tan(elevation_rad)

    def pixel_to_ray(self, u_px: float, v_px: float) -> np.ndarray:
        """Unit vector of the ray through pixel ``(u, v)`` in the camera frame (x right, y down, z forward)."""
        ray = np.array([(u_px - self.cx_px) / self.fx_px, (v_px - self.cy_px) / self.fy_px, 1.0])
        return ray / np.linalg.norm(ray)

    def rotate_pixel(self, u_px: float, v_px: float, d_yaw_rad: float, d_pitch_rad: float) -> tuple[float, float]:
        """Where a fixed world point seen at ``(u, v)`` appears after the camera rotates.

        ``d_yaw_rad``: camera rotation to the right (positive) about its y axis; ``d_pitch_rad``: camera
        rotation up (positive). Small-angle decoupled model: the azimuth shrinks by the yaw, the elevation
        grows by the pitch (turning right moves the scene left; tilting up moves it down).
        """
        az, el = self.pixel_to_angles(u_px, v_px)
        az = _clamp(az - d_yaw_rad, -1.5, 1.5)
        el = _clamp(el + d_pitch_rad, -1.5, 1.5)
        return self.angles_to_pixel(az, el)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def rot_x(a_rad: float) -> np.ndarray:
    """Rotation matrix about x by ``a_rad`` (right-handed)."""
    c, s = math.cos(a_rad), math.sin(a_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a_rad: float) -> np.ndarray:
    """Rotation matrix about y by ``a_rad`` (right-handed; in FRD a positive angle raises the nose)."""
    c, s = math.cos(a_rad), math.sin(a_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a_rad: float) -> np.ndarray:
    """Rotation matrix about z by ``a_rad`` (right-handed; in FRD/NED a positive angle turns right)."""
    c, s = math.cos(a_rad), math.sin(a_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ned_from_body(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Rotation taking body FRD vectors to world NED (ZYX Euler angles, radians)."""
    return rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)


def body_from_camera(gimbal_pitch_rad: float, gimbal_yaw_rad: float) -> np.ndarray:
    """Rotation taking camera-frame vectors to body FRD for a gimbal at the given pitch/yaw (radians,
    relative to the body; zero = camera looking forward along the body x axis)."""
    return rot_z(gimbal_yaw_rad) @ rot_y(gimbal_pitch_rad) @ _FRD_FROM_CAMERA


def camera_ray_ned(
    intrinsics: CameraIntrinsics,
    u_px: float,
    v_px: float,
    roll_rad: float,
    pitch_rad: float,
    yaw_rad: float,
    gimbal_pitch_rad: float,
    gimbal_yaw_rad: float,
) -> np.ndarray:
    """Unit vector (NED) of the ray through pixel ``(u, v)`` given vehicle attitude and gimbal angles."""
    ray_cam = intrinsics.pixel_to_ray(u_px, v_px)
    return ned_from_body(roll_rad, pitch_rad, yaw_rad) @ body_from_camera(gimbal_pitch_rad, gimbal_yaw_rad) @ ray_cam


def ground_intersection_ned(ray_ned: np.ndarray, height_agl_m: float, min_depression_rad: float) -> np.ndarray | None:
    """Offset (NED, metres) from the camera to where ``ray_ned`` meets flat ground ``height_agl_m`` below.

    Returns ``None`` when the ray points less than ``min_depression_rad`` below the horizon (the
    intersection would be far away or behind) or the height is not positive.
    """
    down = float(ray_ned[2])
    if not height_agl_m > 0.0 or down < math.sin(min_depression_rad):
        return None
    return ray_ned * (height_agl_m / down)


def wrap_angle_rad(a_rad: float) -> float:
    """Angle wrapped to ``[-pi, pi)`` radians."""
    return (a_rad + math.pi) % (2.0 * math.pi) - math.pi
