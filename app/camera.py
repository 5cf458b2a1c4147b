"""Camera matrices for one frame (column-vector convention: clip = proj @ view @ world)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyrr


@dataclass(frozen=True)
class CameraState:
    position: np.ndarray   # (3,) world
    view: np.ndarray       # 4x4
    projection: np.ndarray  # 4x4
    near: float
    far: float

    @property
    def view_projection(self) -> np.ndarray:
        return self.projection @ self.view

    @property
    def inverse_view_projection(self) -> np.ndarray:
        return np.linalg.inv(self.view_projection)


def camera_state(position: np.ndarray, target: np.ndarray, up: np.ndarray, fov_y_deg: float,
                 aspect: float, near: float, far: float) -> CameraState:
    # pyrr builds matrices for row vectors (p @ M); transpose to column-vector form.
    view = pyrr.matrix44.create_look_at(position, target, up, dtype=np.float64).T
    projection = pyrr.matrix44.create_perspective_projection(
        fov_y_deg, aspect, near, far, dtype=np.float64).T
    return CameraState(np.asarray(position, np.float64), view, projection, near, far)


def gl_matrix(m: np.ndarray) -> bytes:
    """A column-vector 4x4 (or 3x3) as GL's column-major float32 bytes."""
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()
