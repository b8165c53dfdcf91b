"""The synthetic aerial camera: renders what a camera on the vehicle sees, with exact ground truth.

Geometry (all right-handed): world NED metres relative to home, flat ground at ``down = 0``; vehicle attitude
roll/pitch/yaw (radians, ZYX); gimbal pitch/yaw relative to the body (radians; pitch negative = looking
down). Camera frame x right, y down, z forward; pinhole intrinsics from resolution and horizontal field of
view (:class:`control.camera_model.CameraIntrinsics`). Images are H x W x 3 uint8 RGB; boxes ``(x, y, w, h)``
in image pixels (top-left + size).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from control.camera_model import CameraIntrinsics, body_from_camera, ned_from_body, rot_z
from sim_replay.synthetic.ground import GroundMap, build_ground
from sim_replay.synthetic.paths import GroundState, PathMotion
from sim_replay.synthetic.scenario import Scenario, TargetSpec

_SUN = np.array([0.4, -0.3, -0.87]) / np.linalg.norm([0.4, -0.3, -0.87])  # NED direction towards the sun
_SKY_RGB = np.array([175, 195, 215], np.float32)


@dataclass(frozen=True)
class CameraPose:
    """Camera position and orientation.

    Attributes:
        north_m, east_m: vehicle position (NED metres from home).
        height_m: height above the ground (metres, positive up).
        roll_rad, pitch_rad, yaw_rad: vehicle attitude (radians; yaw clockwise from north).
        gimbal_pitch_rad, gimbal_yaw_rad: gimbal angles relative to the body (radians).
        stabilised: a 3-axis stabilised gimbal (body roll and pitch do not tilt the camera).
        yaw_rate_rad_s, pitch_rate_rad_s: camera angular rates, for motion blur.
    """

    north_m: float
    east_m: float
    height_m: float
    yaw_rad: float
    gimbal_pitch_rad: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    gimbal_yaw_rad: float = 0.0
    stabilised: bool = True
    yaw_rate_rad_s: float = 0.0
    pitch_rate_rad_s: float = 0.0

    def ned_from_camera(self) -> np.ndarray:
        """Rotation taking camera-frame vectors to NED."""
        body = rot_z(self.yaw_rad) if self.stabilised else ned_from_body(self.roll_rad, self.pitch_rad, self.yaw_rad)
        return body @ body_from_camera(self.gimbal_pitch_rad, self.gimbal_yaw_rad)

    @property
    def position_ned(self) -> np.ndarray:
        return np.array([self.north_m, self.east_m, -self.height_m])


@dataclass(frozen=True)
class ObjectTruth:
    """Ground truth of one object in one frame.

    Attributes:
        box_xywh: bounding box of its projection clipped to the image (pixels), ``None`` when not in view.
        visible_fraction: visible pixels / full projected area (0..1): accounts for the image border and
            occluders.
        in_frame_fraction: part of the projected area inside the image (0..1).
        occluded_fraction: part of the in-frame area hidden by occluders (0..1).
        state: where it is on the ground.
    """

    box_xywh: Optional[tuple[float, float, float, float]]
    visible_fraction: float
    in_frame_fraction: float
    occluded_fraction: float
    state: GroundState


@dataclass(frozen=True)
class RenderedFrame:
    """One rendered frame: ``image`` (RGB), ``t_s``, the target's truth and the distractors' truths."""

    image: np.ndarray
    t_s: float
    target: ObjectTruth
    distractors: tuple[ObjectTruth, ...] = ()


@dataclass
class _Object:
    spec: TargetSpec
    motion: PathMotion
    size_m: tuple[float, float, float]
    sprite: np.ndarray


def _car_sprite(rng: np.random.Generator, color: np.ndarray, kind: str) -> np.ndarray:
    """Top view (front = row 0), 48 x 96 px (truck: 40 x 128; person: 24 x 24)."""
    if kind == "person":
        s = np.zeros((24, 24, 3), np.uint8)
        s[:] = (color * 0.8).astype(np.uint8)
        cv2.ellipse(s, (12, 12), (11, 7), 0, 0, 360, tuple(int(c) for c in color), -1)
        cv2.circle(s, (12, 12), 5, (60, 45, 35), -1)
        return s
    h, w = (128, 40) if kind == "truck" else (96, 48)
    s = np.zeros((h, w, 3), np.float32)
    s[:] = color
    if kind == "truck":
        s[: h // 4] = color * 0.8
        cv2.rectangle(s, (4, 4), (w - 5, h // 4 - 6), (40, 45, 55), -1)
        cv2.rectangle(s, (2, h // 4 + 2), (w - 3, h - 3), tuple(float(c) for c in np.clip(color * 1.15, 0, 255)), -1)
    else:
        cv2.rectangle(s, (5, int(h * 0.22)), (w - 6, int(h * 0.38)), (35, 40, 50), -1)  # windscreen
        cv2.rectangle(s, (6, int(h * 0.72)), (w - 7, int(h * 0.82)), (35, 40, 50), -1)  # rear window
        cv2.rectangle(s, (6, int(h * 0.40)), (w - 7, int(h * 0.70)), tuple(float(c) for c in np.clip(color * 1.12, 0, 255)), -1)
        cv2.rectangle(s, (0, 0), (w - 1, h - 1), tuple(float(c) for c in color * 0.6), 2)
    s += rng.normal(0, 6, s.shape)
    return np.clip(s, 0, 255).astype(np.uint8)


def _canopy_texture(rng: np.random.Generator, size: int = 64) -> np.ndarray:
    base = rng.random((size // 8, size // 8)).astype(np.float32)
    n = cv2.resize(base, (size, size), interpolation=cv2.INTER_CUBIC) * 0.6 + rng.random((size, size)) * 0.4
    img = np.stack([40 + 40 * n, 80 + 70 * n, 30 + 30 * n], axis=-1)
    return np.clip(img, 0, 255).astype(np.uint8)


class SyntheticCamera:
    """Renders frames of a :class:`Scenario` for any camera pose."""

    def __init__(self, scenario: Scenario, ground: Optional[GroundMap] = None) -> None:
        self.scenario = scenario
        c = scenario.camera
        self.intrinsics = CameraIntrinsics.from_fov(c.width_px, c.height_px, math.radians(c.hfov_deg))
        i = self.intrinsics
        self.K = np.array([[i.fx_px, 0, i.cx_px], [0, i.fy_px, i.cy_px], [0, 0, 1.0]])
        self._K_inv_T = np.linalg.inv(self.K).T
        self.ground = ground or build_ground(scenario)
        rng = np.random.default_rng(scenario.seed + 2000)
        self.objects: list[_Object] = []
        for t in scenario.targets:
            size = t.dimensions_m()
            self.objects.append(_Object(t, t.path_motion(),
                                        size, _car_sprite(rng, np.array(t.color_rgb, np.float32), t.kind)))
        self.target_index = next(k for k, t in enumerate(scenario.targets) if t.role == "target")
        self._canopy = _canopy_texture(rng)
        self._deck = cv2.resize(self.ground.pyramid[0][:64, :64], (64, 64)) // 2 + 60
        self._rng = np.random.default_rng(scenario.seed + 3000)
        step = 8
        v, u = np.mgrid[0:c.height_px:step, 0:c.width_px:step]
        self._coarse_shape = u.shape
        self._pix_coarse = np.stack([u + step / 2, v + step / 2, np.ones_like(u, dtype=np.float64)], -1).reshape(-1, 3)

    # ------------------------------------------------------------------ projection
    def project(self, pose: CameraPose, points_ned: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (N, 3) NED points: returns (N, 2) pixels and (N,) depth along the optical axis (m)."""
        R = pose.ned_from_camera()
        Xc = (np.asarray(points_ned, np.float64) - pose.position_ned) @ R  # = R^T (P - C) row-wise
        z = Xc[:, 2]
        zs = np.where(np.abs(z) < 1e-6, 1e-6, z)
        uv = np.stack([self.K[0, 0] * Xc[:, 0] / zs + self.K[0, 2], self.K[1, 1] * Xc[:, 1] / zs + self.K[1, 2]], 1)
        return uv, z

    def _plane_homography(self, pose: CameraPose, height_m: float) -> np.ndarray:
        """3x3 homography taking ``[north, east, 1]`` on the horizontal plane ``height_m`` above ground to
        homogeneous image pixels."""
        Rt = pose.ned_from_camera().T
        t = Rt @ (np.array([0.0, 0.0, -height_m]) - pose.position_ned)
        return self.K @ np.column_stack([Rt[:, 0], Rt[:, 1], t])

    # ------------------------------------------------------------------ rendering
    def render(self, t_s: float, pose: CameraPose, effects: bool = True) -> RenderedFrame:
        """Render the scene at time ``t_s`` seen from ``pose``; ``effects`` adds lighting change, motion blur
        and sensor noise as configured in the scenario."""
        img = self._render_ground(pose).astype(np.float32)
        truths: list[Optional[ObjectTruth]] = [None] * len(self.objects)
        masks = []
        for k, obj in enumerate(self.objects):
            st = obj.motion.state(t_s)
            m, hull_area, hull_in = self._draw_object(img, pose, obj, st)
            masks.append((m, hull_area, hull_in, st))
        occ = self._draw_occluders(img, pose)
        for k, (m, hull_area, hull_in, st) in enumerate(masks):
            truths[k] = self._truth(m, occ, hull_area, hull_in, st)
        if effects:
            img = self._effects(img, t_s, pose)
        out = np.clip(img, 0, 255).astype(np.uint8)
        target = truths[self.target_index]
        others = tuple(tr for k, tr in enumerate(truths) if k != self.target_index)
        return RenderedFrame(out, t_s, target, others)

    def _render_ground(self, pose: CameraPose) -> np.ndarray:
        c = self.scenario.camera
        W, H = c.width_px, c.height_px
        R = pose.ned_from_camera()
        centre = R @ np.array([0.0, 0.0, 1.0])
        gm = self.ground
        dist_c = pose.height_m / max(centre[2], 0.05)
        gsd = dist_c / self.K[0, 0]
        level = int(np.clip(np.floor(np.log2(max(gsd / gm.meters_per_px, 1.0))), 0, len(gm.pyramid) - 1))
        Hm = self._plane_homography(pose, 0.0) @ gm.texture_to_ne(level)
        ground = cv2.warpPerspective(gm.pyramid[level], Hm, (W, H), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=(90, 110, 70)).astype(np.float32)
        # Aerial haze / sky by distance along each ray, on a coarse grid (it varies smoothly).
        rays = self._pix_coarse @ (self._K_inv_T @ R.T)
        down = rays[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            dist = np.where(down > 1e-6, pose.height_m * np.linalg.norm(rays, axis=1) / down, np.inf)
        haze_small = (1.0 - np.exp(-dist / 900.0)).reshape(self._coarse_shape).astype(np.float32)
        if haze_small.max() < 0.02:
            return ground
        haze = cv2.resize(haze_small, (W, H), interpolation=cv2.INTER_LINEAR)[..., None]
        return ground * (1 - haze) + _SKY_RGB * haze

    def _corners(self, obj: _Object, st: GroundState) -> np.ndarray:
        L, Wd, Hh = obj.size_m
        ch, sh = math.cos(st.heading_rad), math.sin(st.heading_rad)
        fwd, right = np.array([ch, sh]), np.array([-sh, ch])
        base = np.array([st.north_m, st.east_m])
        local = [(+L / 2, -Wd / 2), (+L / 2, +Wd / 2), (-L / 2, +Wd / 2), (-L / 2, -Wd / 2)]  # FL, FR, RR, RL
        ne = np.array([base + a * fwd + b * right for a, b in local])
        bottom = np.column_stack([ne, np.zeros(4)])
        top = np.column_stack([ne, np.full(4, -Hh)])
        return np.vstack([bottom, top])

    def _draw_object(self, img: np.ndarray, pose: CameraPose, obj: _Object, st: GroundState):
        H, W = img.shape[:2]
        mask = np.zeros((H, W), np.uint8)
        P = self._corners(obj, st)
        uv, z = self.project(pose, P)
        if np.any(z < 0.5):
            return mask, 0.0, 0.0
        hull = cv2.convexHull(uv.astype(np.float32))
        hull_area = float(cv2.contourArea(hull))
        if hull_area < 1e-3:
            return mask, 0.0, 0.0
        color = np.array(obj.spec.color_rgb, np.float32)
        cam = pose.position_ned
        faces = [(0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
        for f in faces:
            pts3 = P[list(f)]
            normal = np.cross(pts3[1] - pts3[0], pts3[3] - pts3[0])
            centre = pts3.mean(0)
            if np.dot(normal, centre - (P[:4].mean(0))) < 0:
                normal = -normal
            if np.dot(normal, cam - centre) <= 0:
                continue
            shade = 0.35 + 0.55 * max(0.0, float(np.dot(normal / np.linalg.norm(normal), _SUN)))
            poly = uv[list(f)].round().astype(np.int32)
            cv2.fillConvexPoly(img, poly, tuple(float(v) for v in color * shade), cv2.LINE_AA)
            cv2.fillConvexPoly(mask, poly, 255)
        top = uv[4:8].astype(np.float32)
        sh, sw = obj.sprite.shape[:2]
        src = np.float32([[0, 0], [sw, 0], [sw, sh], [0, sh]])
        x0, y0 = np.floor(top.min(0)).astype(int)
        x1, y1 = np.ceil(top.max(0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
        if x1 > x0 and y1 > y0:
            Hs = cv2.getPerspectiveTransform(src, top - np.float32([x0, y0]))
            roi_w, roi_h = x1 - x0, y1 - y0
            warped = cv2.warpPerspective(obj.sprite, Hs, (roi_w, roi_h), flags=cv2.INTER_LINEAR)
            wmask = cv2.warpPerspective(np.full((sh, sw), 255, np.uint8), Hs, (roi_w, roi_h), flags=cv2.INTER_LINEAR)
            a = (wmask.astype(np.float32) / 255.0)[..., None]
            roi = img[y0:y1, x0:x1]
            roi[:] = roi * (1 - a) + warped.astype(np.float32) * 0.95 * a
            mask[y0:y1, x0:x1] = np.maximum(mask[y0:y1, x0:x1], wmask)
        hull_in = np.zeros((H, W), np.uint8)
        cv2.fillConvexPoly(hull_in, hull.round().astype(np.int32), 1)
        return mask, hull_area, float(hull_in.sum())

    def _draw_occluders(self, img: np.ndarray, pose: CameraPose) -> np.ndarray:
        H, W = img.shape[:2]
        occ = np.zeros((H, W), np.uint8)
        for o in self.scenario.occluders:
            n0, e0 = o.center_ne_m
            if o.kind == "tree":
                ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
                ne = np.column_stack([n0 + o.radius_m * np.cos(ang), e0 + o.radius_m * np.sin(ang)])
                tex = self._canopy
            else:
                hd = math.radians(o.heading_deg)
                fwd, right = np.array([math.cos(hd), math.sin(hd)]), np.array([-math.sin(hd), math.cos(hd)])
                L, Wd = o.size_m
                ne = np.array([np.array([n0, e0]) + a * fwd + b * right
                               for a, b in ((L / 2, -Wd / 2), (L / 2, Wd / 2), (-L / 2, Wd / 2), (-L / 2, -Wd / 2))])
                tex = self._deck
            P = np.column_stack([ne, np.full(len(ne), -o.height_m)])
            uv, z = self.project(pose, P)
            if np.any(z < 0.5):
                continue
            poly = uv.round().astype(np.int32)
            m = np.zeros((H, W), np.uint8)
            cv2.fillPoly(m, [poly], 255, cv2.LINE_AA)
            if not m.any():
                continue
            # Texture: map the texture square onto the occluder's bounding square on its plane.
            n_min, e_min = ne.min(0)
            n_max, e_max = ne.max(0)
            th, tw = tex.shape[:2]
            tex_to_ne = np.array([[0, -(n_max - n_min) / th, n_max], [(e_max - e_min) / tw, 0, e_min], [0, 0, 1.0]])
            Ht = self._plane_homography(pose, o.height_m) @ tex_to_ne
            warped = cv2.warpPerspective(tex, Ht, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            a = (m.astype(np.float32) / 255.0)[..., None]
            img[:] = img * (1 - a) + warped.astype(np.float32) * a
            occ = np.maximum(occ, m)
        return occ

    @staticmethod
    def _truth(mask: np.ndarray, occ: np.ndarray, hull_area: float, hull_in_px: float, st: GroundState) -> ObjectTruth:
        """Truth from the object's coverage ``mask`` (0..255 per pixel; a pixel belongs to the object when more
        than half covered) and the occluders' ``occ``. No pixel more than half covered (a sub-pixel target far
        away, or a sliver at the image border) means not visible: no box, visible fraction 0."""
        if hull_area <= 0:
            return ObjectTruth(None, 0.0, 0.0, 0.0, st)
        obj_px = mask > 127
        in_frame = min(1.0, hull_in_px / hull_area)
        if not obj_px.any():
            return ObjectTruth(None, 0.0, in_frame if mask.any() else 0.0, 0.0, st)
        n_obj = float(obj_px.sum())
        hidden = float((obj_px & (occ > 127)).sum())
        visible = max(0.0, min(1.0, (n_obj - hidden) / hull_area))
        ys, xs = np.nonzero(obj_px)
        x0, y0, x1, y1 = xs.min(), ys.min(), xs.max() + 1, ys.max() + 1
        box = (float(x0), float(y0), float(x1 - x0), float(y1 - y0))
        return ObjectTruth(box, visible, in_frame, hidden / max(n_obj, 1.0), st)

    def _effects(self, img: np.ndarray, t_s: float, pose: CameraPose) -> np.ndarray:
        e = self.scenario.effects
        gain = 1.0 + e.lighting_amplitude * math.sin(2 * math.pi * t_s / e.lighting_period_s)
        img = img * gain
        if e.motion_blur and e.exposure_s > 0:
            bx = pose.yaw_rate_rad_s * e.exposure_s * self.K[0, 0]
            by = pose.pitch_rate_rad_s * e.exposure_s * self.K[1, 1]
            length = math.hypot(bx, by)
            if length >= 1.5:
                n = int(min(31, math.ceil(length)) | 1)
                k = np.zeros((n, n), np.float32)
                c = n // 2
                cv2.line(k, (int(c - bx / length * c), int(c - by / length * c)),
                         (int(c + bx / length * c), int(c + by / length * c)), 1.0, 1)
                img = cv2.filter2D(img, -1, k / max(k.sum(), 1.0))
        if e.noise_sigma > 0:
            img = img + self._rng.normal(0, e.noise_sigma, img.shape).astype(np.float32)
        return img
