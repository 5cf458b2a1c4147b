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


# The R2 sequence (Roberts 2018): frame n's point is frac(offset + n * (1/g, 1/g^2)) with g
# the plastic number, the 2D analogue of the golden ratio; any n consecutive frames cover
# the pixel about evenly.
_PLASTIC = 1.32471795724474602596
_R2_STEP = np.array([1.0 / _PLASTIC, 1.0 / _PLASTIC**2])


def pixel_jitter(frame: int, seed: int) -> np.ndarray:
    """Frame `frame`'s sample position in the pixel, (x, y) in [-0.5, 0.5) pixels: a box
    filter over frames. The sequence is rotated (Cranley-Patterson) by the seed, so other
    seeds sample other points."""
    offset = np.random.default_rng([seed, 0x9E37]).random(2)
    return np.mod(offset + frame * _R2_STEP, 1.0) - 0.5


def jittered(state: CameraState, offset: np.ndarray, size: tuple[int, int]) -> CameraState:
    """`state` with its image shifted by `offset` pixels (x right, y up): the projection
    moves every NDC point by 2 * offset / size, so pixel centres sample that much off."""
    shift = np.eye(4)
    shift[0, 3], shift[1, 3] = 2.0 * offset[0] / size[0], 2.0 * offset[1] / size[1]
    projection = shift @ state.projection
    return CameraState(state.position, state.view, projection, state.near, state.far)
