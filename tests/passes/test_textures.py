"""Texture paths of the G-buffer: an sRGB albedo texture and a tangent-space normal map."""

from __future__ import annotations

import numpy as np
from PIL import Image

from tests.helpers import render_layers, write_scene

SCENE = """
[render]
size = [32, 32]
bounces = 0
[camera]
position = [0.0, 3.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 40.0
[materials.textured]
albedo = [1.0, 1.0, 1.0]
albedo_texture = "albedo.png"
{normal_map}
[[meshes]]
primitive = "plane"
size = [3.0, 3.0]
material = "textured"
[sun]
direction = [0.0, 1.0, 0.0]
irradiance = [1.0, 1.0, 1.0]
"""


def _write_textures(tmp_path) -> None:
    # Albedo: left half sRGB 188 (linear 0.5), right half 255 (linear 1.0), red channel only.
    albedo = np.zeros((16, 16, 3), np.uint8)
    albedo[:, :8, 0] = 188
    albedo[:, 8:, 0] = 255
    Image.fromarray(albedo).save(tmp_path / "albedo.png")
    # Normal map: a constant tangent-space normal tilted 45 degrees towards +u.
    tilted = np.array([np.sin(np.pi / 4), 0.0, np.cos(np.pi / 4)])
    normal = np.tile(((tilted * 0.5 + 0.5) * 255 + 0.5).astype(np.uint8), (16, 16, 1))
    Image.fromarray(normal).save(tmp_path / "normal.png")


def test_albedo_texture_is_decoded_from_srgb(ctx, tmp_path) -> None:
    _write_textures(tmp_path)
    layers = render_layers(ctx, write_scene(tmp_path, SCENE.format(normal_map="")))
    albedo = layers["albedo"]
    covered = layers["mesh_id"][..., 0] >= 0
    assert covered.all()
    # One column in each half, away from the seam (filtering blends across it); which half
    # lands left depends on the plane's UV orientation, not on the decoding under test.
    halves = sorted([albedo[:, 2, 0].mean(), albedo[:, 29, 0].mean()])
    np.testing.assert_allclose(halves, [0.5029, 1.0], atol=0.005)  # sRGB 188 -> 0.5029
    assert np.abs(albedo[..., 1:]).max() < 1e-3


def test_texture_normal_map_tilts_the_shading_normal(ctx, tmp_path) -> None:
    _write_textures(tmp_path)
    normal_map = 'normal_map = { type = "texture", texture = "normal.png", strength = 1.0 }'
    layers = render_layers(ctx, write_scene(tmp_path, SCENE.format(normal_map=normal_map)))
    shading, geometric = layers["normal"], layers["normal_geometric"]
    np.testing.assert_allclose(geometric[..., 1], 1.0, atol=1e-3)
    cosine = np.sum(shading * geometric, axis=-1)
    np.testing.assert_allclose(cosine, np.cos(np.pi / 4), atol=0.02)
    # The sun straight above: Lambert on the tilted normal.
    np.testing.assert_allclose(layers["irradiance"][..., 1], np.cos(np.pi / 4), rtol=0.03)


# A textured floor bounces sunlight onto a white wall at its far edge (z = -2, facing +z);
# the sun, tilted away from the wall, lights the floor only. The texture's half near the
# wall (v > 0.5: the image's top rows) is red for x < 0 and green for x > 0; the far half
# is blue, so a texture read upside down would show as blue on the wall.
BOUNCE_SCENE = """
[render]
size = [32, 32]
bounces = 1
encoding = "rgb"
[camera]
position = [0.0, 1.0, 2.0]
target = [0.0, 1.0, -2.0]
fov = 60.0
[materials.textured]
albedo = [1.0, 1.0, 1.0]
albedo_texture = "halves.png"
[materials.white]
albedo = [0.8, 0.8, 0.8]
[[meshes]]
primitive = "plane"
size = [4.0, 4.0]
material = "textured"
[[meshes]]
primitive = "plane"
size = [4.0, 4.0]
material = "white"
rotate = [90.0, 0.0, 0.0]
translate = [0.0, 2.0, -2.0]
[sun]
direction = [0.0, 1.0, -0.3]
irradiance = [3.0, 3.0, 3.0]
"""


def bounce_colours(ctx, tmp_path, **settings) -> tuple[np.ndarray, np.ndarray]:
    """Mean converged irradiance (rgb) on the wall's lower part, x < -0.5 and x > 0.5."""
    halves = np.zeros((16, 16, 3), np.uint8)
    halves[:8, :8, 0] = 255
    halves[:8, 8:, 1] = 255
    halves[8:, :, 2] = 255
    Image.fromarray(halves).save(tmp_path / "halves.png")
    layers = render_layers(ctx, write_scene(tmp_path, BOUNCE_SCENE), accumulate=True,
                           **{"frames": 64, "spp": 4, **settings})
    wall = (layers["mesh_id"][..., 0] == 1) & (layers["position"][..., 1] < 1.0)
    x = layers["position"][..., 0]
    irradiance = layers["irradiance"][..., :3]
    return irradiance[wall & (x < -0.5)].mean(axis=0), irradiance[wall & (x > 0.5)].mean(axis=0)


def test_bounce_hits_read_the_albedo_texture(ctx, tmp_path) -> None:
    """The wall near the floor's red half is red, near its green half green, in the same
    measure (mirror images, within 10%); blue, the floor's far half, reaches it less than
    red and green together (read upside down, blue would be the near half and outweigh
    them). Each material's mean texture colour, which bounce rays saw before, gave both
    sides one colour. Measured (64 frames x 4 spp): left R/G 4.70, right G/R 4.39,
    B/(R+G) 0.76 and 0.75; before: R/G 1.00 on both sides, B/(R+G) 2.10."""
    left, right = bounce_colours(ctx, tmp_path)
    red_over_green, green_over_red = left[0] / left[1], right[1] / right[0]
    assert red_over_green > 3.0 and green_over_red > 3.0, (left, right)
    np.testing.assert_allclose(red_over_green, green_over_red, rtol=0.1)
    for side in (left, right):
        assert side[2] < side[0] + side[1], side
