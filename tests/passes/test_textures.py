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
