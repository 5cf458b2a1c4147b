"""Pixel-area sampling in --accumulate: each frame's G-buffer (and the sky's view rays)
samples its own point of the pixel, so the converged image is each pixel's box-filtered
average; without --accumulate pixel centres are sampled, as before."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.camera import camera_state, jittered, pixel_jitter
from tests.helpers import render_layers, write_scene

SIZE = 16
HEIGHT = 3.0
FOV = 30.0
SKY_L = 0.8
ALBEDO = 0.5
# The plane's edges at fractional pixel columns: x = +-EDGE_X maps to 8 +- 2.3 pixels.
HALF_VIEW = HEIGHT * math.tan(math.radians(FOV / 2))
EDGE_X = 2.3 / (SIZE / 2) * HALF_VIEW

# Looking straight down at a strip of plane (along z, it fills every row) under a constant
# sky: with rgb and no bounces each sample of the plane's irradiance is exactly pi * L, so
# the only randomness left is where in the pixel each frame samples.
SCENE = f"""
[render]
size = [{SIZE}, {SIZE}]
bounces = 0
[camera]
position = [0.0, {HEIGHT}, 0.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
fov = {FOV}
[materials.grey]
albedo = [{ALBEDO}, {ALBEDO}, {ALBEDO}]
[[meshes]]
primitive = "plane"
size = [{2 * EDGE_X}, 10.0]
material = "grey"
[sky]
type = "constant"
radiance = [{SKY_L}, {SKY_L}, {SKY_L}]
"""


def _covered_fraction() -> np.ndarray:
    """Per column, the part of the pixel the plane covers (the box filter's weight)."""
    left, right = SIZE / 2 - 2.3, SIZE / 2 + 2.3
    columns = np.arange(SIZE)
    return np.clip(np.minimum(columns + 1, right) - np.maximum(columns, left), 0.0, 1.0)


def test_edge_pixels_converge_to_the_covered_fraction(ctx, tmp_path) -> None:
    layers = render_layers(ctx, write_scene(tmp_path, SCENE), accumulate=True, frames=256,
                           spp=1, encoding="rgb", precision="fp32")
    fraction = _covered_fraction()
    assert 0.25 < fraction[10] < 0.35 and 0.25 < fraction[5] < 0.35  # edges mid-pixel
    irradiance = layers["irradiance"][..., 1]
    beauty = layers["beauty"][..., 1]
    plane_irradiance = math.pi * SKY_L
    # albedo / pi * pi L, the albedo as the G-buffer stores it: 10 bits (app/passes/gbuffer.py)
    plane_beauty = round(ALBEDO * 1023) / 1023 * SKY_L
    # Edge columns: the box filter's weights, within the jitter sequence's discrepancy
    # (0.003-0.02 at 128 frames, depending on the seed; below 0.005 at 256 here).
    np.testing.assert_allclose(irradiance / plane_irradiance,
                               np.broadcast_to(fraction, irradiance.shape), atol=0.015)
    np.testing.assert_allclose(beauty, np.broadcast_to(
        fraction * plane_beauty + (1 - fraction) * SKY_L, beauty.shape), atol=0.015 * SKY_L)
    # Flat areas, plane and sky alike, keep their value (to the 1e-4 of fp32 sampling).
    inside, sky = fraction == 1.0, fraction == 0.0
    np.testing.assert_allclose(irradiance[:, inside], plane_irradiance, rtol=1e-3)
    np.testing.assert_allclose(beauty[:, inside], plane_beauty, rtol=1e-3)
    np.testing.assert_allclose(beauty[:, sky], SKY_L, rtol=1e-5)
    assert (irradiance[:, sky] == 0).all()


def test_without_accumulate_pixel_centres_are_sampled(ctx, tmp_path) -> None:
    """The denoised path keeps the pixel centre: an edge pixel is plane or sky, whole."""
    layers = render_layers(ctx, write_scene(tmp_path, SCENE), frames=4, spp=1,
                           encoding="rgb", precision="fp32", denoise="none")
    centre_covered = (np.arange(SIZE) + 0.5 > SIZE / 2 - 2.3) & (np.arange(SIZE) + 0.5
                                                               < SIZE / 2 + 2.3)
    expected = np.where(centre_covered, math.pi * SKY_L, 0.0)
    np.testing.assert_allclose(layers["irradiance"][..., 1],
                               np.broadcast_to(expected, (SIZE, SIZE)), rtol=1e-3)


def test_the_jitter_sequence_covers_the_pixel_evenly() -> None:
    """Offsets in [-0.5, 0.5), any 64 consecutive frames spread over a 4x4 grid of the
    pixel (at least 2 in each cell), other seeds other points."""
    offsets = np.array([pixel_jitter(frame, 7) for frame in range(10, 74)])
    assert (offsets >= -0.5).all() and (offsets < 0.5).all()
    cells, _, _ = np.histogram2d(offsets[:, 0], offsets[:, 1], bins=4,
                                 range=[[-0.5, 0.5], [-0.5, 0.5]])
    assert cells.min() >= 2
    assert not np.allclose(pixel_jitter(3, 7), pixel_jitter(3, 8))


@pytest.mark.parametrize("offset", [(0.25, -0.4), (-0.5, 0.1)])
def test_jittered_projection_moves_the_image_by_the_offset(offset) -> None:
    state = camera_state(np.array([0.0, 1.0, 5.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]),
                         40.0, 1.5, 0.1, 50.0)
    size = (30, 20)
    point = np.array([0.3, -0.2, 1.0, 1.0])

    def pixel(s) -> np.ndarray:
        clip = s.view_projection @ point
        return (clip[:2] / clip[3] + 1.0) / 2.0 * np.array(size)

    moved = pixel(jittered(state, np.array(offset), size)) - pixel(state)
    np.testing.assert_allclose(moved, offset, atol=1e-9)


# Looking at the horizon of a sky whose gradient has a kink there (zenith bright, ground
# dark): only the sky is in view (the plane is far below the camera's field).
HORIZON = """
[render]
size = [{w}, {h}]
bounces = 0
[camera]
position = [0.0, 50.0, 0.0]
target = [0.0, 50.0, -10.0]
fov = 20.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [1.0, 1.0]
material = "grey"
[sky]
type = "gradient"
zenith = [20.0, 20.0, 20.0]
horizon = [1.0, 1.0, 1.0]
ground = [0.0, 0.0, 0.0]
"""


def test_sky_pixels_are_box_filtered_too(ctx, tmp_path) -> None:
    """The sky's view rays move with the G-buffer: the jittered mean is the pixel's box
    average (here: of 8x8 centre samples of it), where the centre sample is not."""
    size, fine = 13, 8  # odd: the horizon runs through the middle row's centres

    def render(scale: int, **changes) -> np.ndarray:
        path = write_scene(tmp_path, HORIZON.format(w=size * scale, h=size * scale),
                           f"horizon{scale}.toml")
        layers = render_layers(ctx, path, spp=1, encoding="rgb", precision="fp32", **changes)
        assert (layers["mesh_id"] < 0).all()
        return layers["beauty"][..., 1]

    box = render(fine, frames=1).reshape(size, fine, size, fine).mean(axis=(1, 3))
    jittered_mean = render(1, accumulate=True, frames=256)
    centre = render(1, frames=1)
    np.testing.assert_allclose(jittered_mean, box, rtol=0.01)
    assert np.abs(centre / box - 1).max() > 0.05  # the kink row: a test that can fail


def test_pixel_area_sampling_of_t_is_refused(ctx, tmp_path) -> None:
    """t's mean T over a pixel that covers two surfaces mixes their light (the Cornell
    box's small box came out 14% dark at its edges), so asking for it is one line."""
    from app.renderer import RenderError

    with pytest.raises(RenderError, match="--encoding t: pixel-area sampling"):
        render_layers(ctx, write_scene(tmp_path, SCENE), accumulate=True, frames=1,
                      encoding="t", jitter=True)


def test_t_and_sh_keep_pixel_centres_by_default_rgb_samples_the_area(ctx, tmp_path) -> None:
    """Only rgb's box-filtered mean is exact; a mean T over two surfaces is not (the
    Cornell box's small box was 14% dark at its edges with t jittered)."""
    from app.features import default_jitter
    from app.settings import RenderSettings

    for encoding, expected in (("rgb", True), ("t", False), ("sh", False)):
        settings = RenderSettings(encoding=encoding)
        assert default_jitter(settings, accumulate=True) is expected
        assert default_jitter(settings, accumulate=False) is False
