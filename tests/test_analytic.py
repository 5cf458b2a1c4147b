"""Converged lighting (--accumulate) against closed forms.

1. A plane under a constant sky of radiance L receives E = pi*L. The hemisphere projection
   must give it; the document's projection gives 2*pi*L (its ambient weight of 1,
   ALGORITHM.md section 4) and the quarter projection 1.25*pi*L: both are checked, so a
   change in either shows.
2. A sphere light of radius r and radiance L seen from a plane point at distance d, angle
   theta: E = pi * L * (r/d)^2 * cos(theta) (exact while the sphere is above the horizon).
   Every projection is exact for light from one direction except for the document's
   +1e-3, which darkens it by Y / (Y + 1e-3) at exposed luma Y: checked as such.

Tolerances are 1% of the expected irradiance except where stated. Under the sky the
ambient part Y - |v| of a finite mean is biased low, because |mean of v| is biased high by
the noise of v's tangential components (+4.6% at 96 samples per pixel, shrinking as 1/n);
the document's and quarter projections weigh that part by 1 and 1/4, so they get 2% at 512
samples per pixel. That bias is a property of T, not of the renderer.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers import render_layers, write_scene

SKY_L = 0.5

SKY_SCENE = f"""
[render]
size = [24, 24]
bounces = 0
[camera]
position = [0.0, 3.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 30.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [6.0, 6.0]
material = "grey"
[sky]
type = "constant"
radiance = [{SKY_L}, {SKY_L}, {SKY_L}]
"""


@pytest.mark.parametrize(("encoding", "projection", "factor", "tolerance"), [
    ("t", "hemisphere", 1.0, 0.01), ("t", "quarter", 1.25, 0.02), ("t", "document", 2.0, 0.02),
    # SH L1 in T's units (shaders/include/signal.glsl, ALGORITHM.md section 4d). Linear,
    # E = (v.N)/2 + Y/4: exact here. Nonlinear: with Y = 2 pi L and |v| = pi L (r = 1/2) on
    # N = Ng, E = (Y/4)(a + (1 - a)(p + 1)) with p = 2, a = 1/3: 7/6 pi L, its largest error
    # in ALGORITHM.md's cases; r's bias from the noise of v counts as for the document's.
    ("sh", "linear", 1.0, 0.01), ("sh", "nonlinear", 7.0 / 6.0, 0.02),
    ("rgb", "document", 1.0, 0.01)])
def test_plane_under_constant_sky(ctx, tmp_path, encoding: str, projection: str, factor: float,
                                  tolerance: float) -> None:
    """`projection` is t's projection, or for sh its sh_irradiance."""
    sh = encoding == "sh"
    layers = render_layers(ctx, write_scene(tmp_path, SKY_SCENE), accumulate=True,
                           frames=64, spp=8, encoding=encoding,
                           projection="document" if sh else projection,
                           **({"sh_irradiance": projection} if sh else {}), precision="fp32")
    assert (layers["mesh_id"] == 0).all(), "the camera must see only the plane"
    mean = layers["irradiance"].mean(axis=(0, 1))
    expected = factor * math.pi * SKY_L
    np.testing.assert_allclose(mean, expected, rtol=tolerance)


SPHERE = {"center": np.array([0.0, 1.0, 0.0]), "radius": 0.05, "radiance": 100.0}
SPHERE_SCENE = f"""
[render]
size = [24, 24]
bounces = 0
[camera]
position = [0.0, 4.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 40.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [8.0, 8.0]
material = "grey"
[[lights]]
type = "sphere"
center = [0.0, 1.0, 0.0]
radius = {SPHERE["radius"]}
radiance = [{SPHERE["radiance"]}, {SPHERE["radiance"]}, {SPHERE["radiance"]}]
"""


def _sphere_irradiance(points: np.ndarray) -> np.ndarray:
    to_light = SPHERE["center"] - points
    d = np.linalg.norm(to_light, axis=-1)
    cos_theta = to_light[..., 1] / d
    return math.pi * SPHERE["radiance"] * (SPHERE["radius"] / d) ** 2 * cos_theta


@pytest.mark.parametrize("projection", ["hemisphere", "quarter", "document"])
def test_sphere_light_irradiance(ctx, tmp_path, projection: str) -> None:
    layers = render_layers(ctx, write_scene(tmp_path, SPHERE_SCENE), accumulate=True,
                           frames=32, projection=projection, precision="fp32")
    on_plane = layers["mesh_id"][..., 0] == 0  # the light's own pixels are left out
    assert on_plane.mean() > 0.9
    measured = layers["irradiance"][on_plane][:, 1]  # white light: any channel
    points = layers["position"][on_plane]
    expected = _sphere_irradiance(points)
    if projection == "document":
        # Its +1e-3 acts on the luma Y in physical units (the EXR's T layers are).
        Y = layers["T.v_I"][on_plane][:, 3]
        expected = expected * Y / (Y + 1e-3)
    ratio = measured.sum() / expected.sum()
    assert abs(ratio - 1.0) < 0.01, f"{projection}: measured/expected = {ratio:.4f}"
