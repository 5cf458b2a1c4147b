"""The viewer's camera: follows the scene's (animated) camera until the user takes over,
then orbits, pans, zooms and flies."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.scene import Camera


@dataclass
class FreeCamera:
    scene_camera: Camera
    extent: float  # scene size, for speeds
    following: bool = True  # True: the scene's camera (and its animation)
    eye: np.ndarray = field(default_factory=lambda: np.zeros(3))
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def pose(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        if self.following:
            eye, target = self.scene_camera.at(time)
            return np.asarray(eye, np.float64), np.asarray(target, np.float64)
        return self.eye, self.target

    def take_over(self, time: float) -> None:
        if self.following:
            self.eye, self.target = (p.copy() for p in self.pose(time))
            self.following = False

    def reset(self) -> None:
        self.following = True

    def _frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        forward = self.target - self.eye
        forward /= max(np.linalg.norm(forward), 1e-12)
        up = np.asarray(self.scene_camera.up, np.float64)
        right = np.cross(forward, up)
        right /= max(np.linalg.norm(right), 1e-12)
        return forward, right, np.cross(right, forward)

    def orbit(self, time: float, dx: float, dy: float) -> None:
        """Drag by (dx, dy) pixels: turn around the target."""
        self.take_over(time)
        offset = self.eye - self.target
        radius = np.linalg.norm(offset)
        yaw = math.atan2(offset[0], offset[2]) - dx * 0.005
        pitch = math.asin(np.clip(offset[1] / max(radius, 1e-12), -1, 1)) + dy * 0.005
        pitch = float(np.clip(pitch, -1.5, 1.5))
        self.eye = self.target + radius * np.array([math.cos(pitch) * math.sin(yaw),
                                                    math.sin(pitch),
                                                    math.cos(pitch) * math.cos(yaw)])

    def pan(self, time: float, dx: float, dy: float) -> None:
        self.take_over(time)
        _, right, up = self._frame()
        step = np.linalg.norm(self.eye - self.target) * 0.002
        shift = (-dx * right + dy * up) * step
        self.eye, self.target = self.eye + shift, self.target + shift

    def zoom(self, time: float, clicks: float) -> None:
        self.take_over(time)
        self.eye = self.target + (self.eye - self.target) * 0.9 ** clicks

    def fly(self, time: float, forward: float, right: float, up: float, seconds: float) -> None:
        """Move eye and target together, half the scene's size per second."""
        self.take_over(time)
        f, r, u = self._frame()
        shift = (forward * f + right * r + up * u) * 0.5 * self.extent * seconds
        self.eye, self.target = self.eye + shift, self.target + shift
