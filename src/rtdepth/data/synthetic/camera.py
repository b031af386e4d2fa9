"""Pinhole intrinsics, camera orientation, and the smooth camera paths of the synthetic scenes.

World frame: x, y horizontal, z up (metres). Camera frame: OpenCV (x right, y down, z forward). A pose is the
4×4 camera-to-world matrix ``[[R, o], [0, 1]]`` whose rotation columns are the camera's right, down and forward
axes in world coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import focal_from_fov

UP = np.array([0.0, 0.0, 1.0])


def intrinsics(size: tuple[int, int], fx_over_width: float) -> np.ndarray:
    """``K`` for an image of ``size = (H, W)``: ``fx = fy = fx_over_width · W``, principal point at the image
    centre ``((W − 1)/2, (H − 1)/2)`` (pixel centres at integer coordinates)."""
    H, W = size
    f = fx_over_width * W
    return np.array([[f, 0.0, (W - 1) / 2.0], [0.0, f, (H - 1) / 2.0], [0.0, 0.0, 1.0]])


def fx_over_width_for_hfov(hfov_deg: float) -> float:
    """``fx / W`` giving a horizontal field of view of ``hfov_deg``: ``1 / (2 tan(hfov/2))``
    (:func:`rtdepth.data.camera.focal_from_fov` for a width of 1)."""
    return focal_from_fov(float(hfov_deg), 1.0)


def look_rotation(yaw: float, pitch: float, roll: float = 0.0) -> np.ndarray:
    """Camera-to-world rotation looking along ``f = (cos p cos y, cos p sin y, sin p)`` (yaw about the world
    up axis, pitch positive upwards), rolled by ``roll`` about ``f``. Columns: right, down, forward, with
    ``right × down = forward`` (a proper rotation)."""
    if not abs(pitch) < np.radians(89.9):
        raise ValueError(f"pitch must lie strictly within ±89.9° (the heading is undefined looking straight up or down), got {np.degrees(pitch):.2f}°")
    cp = np.cos(pitch)
    f = np.array([cp * np.cos(yaw), cp * np.sin(yaw), np.sin(pitch)])
    right = np.cross(f, UP)
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    cr, sr = np.cos(roll), np.sin(roll)
    r2 = cr * right + sr * down
    d2 = -sr * right + cr * down
    return np.stack([r2, d2, f], axis=1)


def pose_matrix(R: np.ndarray, position: np.ndarray) -> np.ndarray:
    """The 4×4 camera-to-world matrix from a rotation and a camera centre."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = position
    return T


@dataclass
class LoopPath:
    """A closed indoor loop, traversed at constant parameter speed ``dtheta`` per frame:

    ``xy(θ) = c + (a cos θ + w₁ cos(2θ + φ₁), b sin θ + w₂ sin(3θ + φ₂))``, ``z(θ) = h + dh sin(2θ + φ₃)``,
    ``θ_i = θ₀ + i·dtheta``. The camera looks along the direction of travel turned by ``look_in`` towards the
    inside of the loop, its yaw offset by a slow sinusoid, with a gently oscillating downward pitch and a small
    roll.
    """

    center: tuple[float, float]
    a: float
    b: float
    theta0: float
    dtheta: float
    wobble: tuple[float, float]
    phases: tuple[float, float, float]
    height: float
    dheight: float
    yaw_amp: float
    yaw_period: float
    yaw_phase: float
    pitch_mean: float
    pitch_amp: float
    pitch_period: float
    roll_amp: float
    look_in: float = 0.0

    def position(self, theta: np.ndarray) -> np.ndarray:
        """World positions ``(..., 3)`` at loop parameters ``theta``."""
        th = np.asarray(theta, dtype=np.float64)
        p1, p2, p3 = self.phases
        x = self.center[0] + self.a * np.cos(th) + self.wobble[0] * np.cos(2 * th + p1)
        y = self.center[1] + self.b * np.sin(th) + self.wobble[1] * np.sin(3 * th + p2)
        z = self.height + self.dheight * np.sin(2 * th + p3)
        return np.stack([x, y, z], axis=-1)

    def tangent(self, theta: float) -> np.ndarray:
        """``d xy / dθ`` in the direction of travel."""
        p1, p2, _ = self.phases
        dx = -self.a * np.sin(theta) - 2 * self.wobble[0] * np.sin(2 * theta + p1)
        dy = self.b * np.cos(theta) + 3 * self.wobble[1] * np.cos(3 * theta + p2)
        return np.sign(self.dtheta) * np.array([dx, dy])

    def sample_xy(self, n: int = 720) -> np.ndarray:
        """``n`` points evenly spaced in θ around the whole loop (for clearance checks)."""
        return self.position(np.linspace(0.0, 2 * np.pi, n, endpoint=False))[:, :2]

    def pose(self, i: int) -> np.ndarray:
        theta = self.theta0 + i * self.dtheta
        tx, ty = self.tangent(theta)
        yaw = (np.arctan2(ty, tx) + np.sign(self.dtheta) * self.look_in
               + self.yaw_amp * np.sin(2 * np.pi * i / self.yaw_period + self.yaw_phase))
        pitch = self.pitch_mean + self.pitch_amp * np.sin(2 * np.pi * i / self.pitch_period + self.phases[2])
        roll = self.roll_amp * np.sin(2 * np.pi * i / (1.7 * self.pitch_period) + self.phases[0])
        return pose_matrix(look_rotation(yaw, pitch, roll), self.position(theta))


@dataclass
class DrivePath:
    """A drive along the street (+x) in a lane: ``x_i = x₀ + v·i``, ``y_i = y₀ + A sin(2π i / T + φ)``, camera
    height ``h`` with a small bounce; heading follows the path, plus small yaw/pitch/roll oscillations."""

    x0: float
    speed: float
    y0: float
    sway: float
    sway_period: float
    phase: float
    height: float
    yaw_amp: float
    pitch_mean: float
    pitch_amp: float
    roll_amp: float
    period2: float

    def position(self, i: np.ndarray) -> np.ndarray:
        i = np.asarray(i, dtype=np.float64)
        x = self.x0 + self.speed * i
        y = self.y0 + self.sway * np.sin(2 * np.pi * i / self.sway_period + self.phase)
        z = self.height + 0.02 * np.sin(2 * np.pi * i / self.period2 + 2 * self.phase)
        return np.stack([x, y, z], axis=-1)

    def pose(self, i: int) -> np.ndarray:
        dy = self.sway * 2 * np.pi / self.sway_period * np.cos(2 * np.pi * i / self.sway_period + self.phase)
        w = 2 * np.pi * i / self.period2
        yaw = np.arctan2(dy, self.speed) + self.yaw_amp * np.sin(w + self.phase)
        pitch = self.pitch_mean + self.pitch_amp * np.sin(1.3 * w)
        roll = self.roll_amp * np.sin(0.7 * w + 1.0)
        return pose_matrix(look_rotation(yaw, pitch, roll), self.position(i))
