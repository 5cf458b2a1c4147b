"""The environment sky ([sky] type = "environment"): its loader, the numpy mirror of its
mapping and importance sampling (app/environment.py), the real shaders against that mirror
(the GPU-built CDF, the pdf and the samples through shaders/tests/environment_sampling.comp),
and rendered images: a constant environment is the constant sky, and importance sampling
(MIS) converges to the image of the hemisphere rays alone."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import pytest

from app import environment as env
from app.features import plan_frame
from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.passes.lighting import auto_exposure
from app.scene import SceneError, load_scene
from app.shared import SSBO_BINDINGS
from tests.helpers import render_layers, write_scene

TEST_SCENE = Path(__file__).parent / "data" / "scenes" / "environment.toml"


def _write_exr(path: Path, rgb: np.ndarray) -> Path:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"RGB": rgb.astype(np.float32)}).write(str(path))
    return path


def _structured_image(width: int = 64, height: int = 32) -> np.ndarray:
    """Lognormal noise, a bright spot, a black row and a few black pixels: every case the
    CDFs must handle (zero-weight bins are never drawn)."""
    rng = np.random.default_rng(3)
    rgb = rng.lognormal(0.0, 1.0, (height, width, 3)).astype(np.float32)
    rgb[5, 40] = 500.0
    rgb[20] = 0.0
    rgb[9, 3:7] = 0.0
    return rgb


SCENE = """
[render]
size = [8, 8]
bounces = 0
[camera]
position = [0.0, 1.0, 3.0]
target = [0.0, 0.0, 0.0]
fov = 40.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [2.0, 2.0]
material = "grey"
[sky]
{sky}
"""


def _env_scene(tmp_path: Path, image: Path, rotation: float = 30.0, intensity: float = 1.0):
    sky = (f'type = "environment"\nimage = "{image.name}"\nintensity = {intensity}\n'
           f"rotation = {rotation}")
    return load_scene(write_scene(tmp_path, SCENE.format(sky=sky)))


# --- the loader


@pytest.mark.parametrize(("sky", "message"), [
    ('type = "environment"', "sky.image: missing required key"),
    ('type = "environment"\nimage = "missing.exr"', "sky.image: no such image file"),
    ('type = "environment"\nimage = "scene.toml"', "sky.image: scene.toml: expected an .exr "
                                                  "or .hdr image"),
    ('type = "environment"\nimage = "broken.exr"', "sky.image: cannot read broken.exr"),
    ('type = "environment"\nimage = "broken.hdr"', "sky.image: cannot read broken.hdr"),
    ('type = "environment"\nimage = "square.exr"', "sky.image: square.exr: expected an "
                                                  "equirectangular image"),
    ('type = "environment"\nimage = "nan.exr"', "sky.image: nan.exr: has negative or "
                                               "non-finite pixels"),
    ('type = "environment"\nimage = "ok.exr"\nintensity = -1', "sky.intensity: expected"),
    ('type = "environment"\nimage = "ok.exr"\nrotation = "x"', "sky.rotation: expected"),
    ('type = "environment"\nimage = 3', "sky.image: expected"),
    ('type = "environment"\nimage = "ok.exr"\nradiance = [1, 1, 1]', "sky.radiance: unknown key"),
])
def test_bad_environment_is_one_line(tmp_path, sky: str, message: str) -> None:
    (tmp_path / "broken.exr").write_bytes(b"not an exr")
    (tmp_path / "broken.hdr").write_bytes(b"#?RADIANCE\nnot really")
    _write_exr(tmp_path / "square.exr", np.ones((8, 8, 3)))
    _write_exr(tmp_path / "nan.exr", np.full((4, 8, 3), np.nan))
    _write_exr(tmp_path / "ok.exr", np.ones((4, 8, 3)))
    path = write_scene(tmp_path, SCENE.format(sky=sky))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"{path}: ") and message in text, text


def test_hdr_and_exr_read_alike(tmp_path) -> None:
    """A Radiance .hdr (through OpenImageIO) holds the image an EXR does, to RGBE's 8-bit
    mantissa; intensity scales it."""
    # RGBE shares one exponent per pixel: channels within a factor 2 keep 7 bits or more
    level = np.random.default_rng(4).lognormal(0.0, 2.0, (8, 16, 1))
    rgb = (level * np.array([1.0, 0.8, 0.6])).astype(np.float32)
    spec = oiio.ImageSpec(16, 8, 3, "float")
    out = oiio.ImageOutput.create(str(tmp_path / "sky.hdr"))
    assert out.open(str(tmp_path / "sky.hdr"), spec) and out.write_image(rgb) and out.close()
    scene = _env_scene(tmp_path, tmp_path / "sky.hdr", intensity=2.0)
    assert scene.sky is not None and scene.sky.kind == "environment"
    np.testing.assert_allclose(scene.sky.environment.radiance, 2.0 * rgb, rtol=1.0 / 64)


# --- the numpy mirror


def test_mapping_conventions() -> None:
    """u = 0.5 looks along -z, 0.25 along -x, v = 0 is the zenith; a rotation of 90 degrees
    (counter-clockwise seen from above) turns -z's image column to -x; uv -> dir -> uv."""
    u, v = np.array([0.5, 0.25, 0.75, 0.1]), np.array([0.5, 0.5, 0.5, 0.0])
    dirs = env.uv_to_direction(u, v, 0.0)
    np.testing.assert_allclose(dirs[:3], [[0, 0, -1], [-1, 0, 0], [1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(dirs[3], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(env.uv_to_direction(0.5, 0.5, 90.0), [-1, 0, 0], atol=1e-12)
    rng = np.random.default_rng(1)
    u, v = rng.random(100), rng.uniform(0.01, 0.99, 100)
    for rotation in (0.0, 30.0, -200.0):
        back = env.direction_to_uv(env.uv_to_direction(u, v, rotation), rotation)
        np.testing.assert_allclose(back, (u, v), atol=1e-9)


def test_numpy_pdf_integrates_to_one_and_samples_follow_it() -> None:
    """The mirror alone: the pdf on a midpoint grid 4x finer than the pixels integrates to 1
    (dw = 2 pi^2 sin(theta) du dv); its samples' pixel histogram is the bins' probability."""
    rgb = _structured_image()
    marginal, conditional = env.build_cdf(rgb)
    h, w = conditional.shape
    u, v = np.meshgrid((np.arange(4 * w) + 0.5) / (4 * w), (np.arange(4 * h) + 0.5) / (4 * h))
    dirs = env.uv_to_direction(u, v, 30.0)
    d_omega = 2 * math.pi ** 2 * np.sin(math.pi * v) / (16 * w * h)
    assert abs(float((env.pdf(dirs, marginal, conditional, 30.0) * d_omega).sum()) - 1) < 1e-6
    samples, sample_pdf = env.sample(np.random.default_rng(2).random((20000, 2)), marginal,
                                     conditional, 30.0)
    su, sv = env.direction_to_uv(samples, 30.0)
    counts = np.bincount((sv * h).astype(int) * w + (su * w).astype(int), minlength=w * h)
    probability = env.bin_probabilities(marginal, conditional).ravel()
    assert counts[probability == 0.0].sum() == 0
    assert probability[20 * w:21 * w].sum() == 0.0  # the black row
    # the drawn pixel's pdf is pdf() at the direction, but on pixel edges (float rounding)
    assert np.isclose(sample_pdf, env.pdf(samples, marginal, conditional, 30.0),
                      rtol=1e-9).mean() > 0.999


# --- the shaders against the mirror


def _run_kernel(ctx, gpu: GpuScene, xi: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    programs = ProgramCache(ctx)
    n = len(xi)
    items = np.zeros((n, 2, 4), np.float32)
    items[:, 0, :2], items[:, 1, :3] = xi, dirs
    source, result = ctx.buffer(items.tobytes()), ctx.buffer(reserve=n * 48)
    try:
        cdf = gpu.environment_cdf(programs)
        program = programs.compute("tests/environment_sampling.comp", {})
        cdf.bind_to_storage_buffer(SSBO_BINDINGS["ENVIRONMENT_CDF"])
        source.bind_to_storage_buffer(0)
        result.bind_to_storage_buffer(1)
        gpu.environment_texture().use(0)
        program["u_environment"].value = 0
        program["u_environment_rotation"].value = gpu.sky_uniforms()["u_environment_rotation"]
        program["count"] = n
        program.run((n + 63) // 64)
        ctx.memory_barrier()
        return np.frombuffer(result.read(), np.float32).reshape(n, 3, 4).astype(np.float64)
    finally:
        for obj in (source, result):
            obj.release()
        programs.release()


def _uniform_sphere(n: int, seed: int) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.fixture
def structured(ctx, tmp_path):
    scene = _env_scene(tmp_path, _write_exr(tmp_path / "sky.exr", _structured_image()))
    gpu = GpuScene(ctx, scene)
    yield scene, gpu
    gpu.release()


def test_gpu_cdf_is_the_mirrors(ctx, structured) -> None:
    scene, gpu = structured
    h, w, _ = scene.sky.environment.radiance.shape
    cdf = np.frombuffer(gpu.environment_cdf(ProgramCache(ctx)).read(), np.float32)
    marginal, conditional = env.build_cdf(scene.sky.environment.radiance)
    np.testing.assert_allclose(cdf[:h], marginal, rtol=1e-5)
    np.testing.assert_allclose(cdf[h:].reshape(h, w), conditional, rtol=1e-5, atol=1e-6)


def test_gpu_pdf_integrates_to_one(ctx, structured) -> None:
    """The shader's pdf at 2^16 uniform directions: 4 pi x its mean is 1 within 4 standard
    errors, and it is the mirror's pdf (but for the few directions on a pixel's edge,
    which float rounding puts in the neighbour); its radiance is the image's."""
    scene, gpu = structured
    n = 1 << 16
    dirs = _uniform_sphere(n, 5)
    out = _run_kernel(ctx, gpu, np.zeros((n, 2)), dirs)
    gpu_pdf = out[:, 1, 1]
    estimate = 4 * math.pi * gpu_pdf
    assert abs(estimate.mean() - 1.0) < 4 * estimate.std() / math.sqrt(n), estimate.mean()
    marginal, conditional = env.build_cdf(scene.sky.environment.radiance)
    expected = env.pdf(dirs, marginal, conditional, 30.0)
    close = np.isclose(gpu_pdf, expected, rtol=1e-4, atol=1e-7)
    assert close.mean() > 0.999, close.mean()
    assert (gpu_pdf[expected == 0.0] == 0.0).mean() > 0.99
    # the lookup (rotation included) is the mirror's bilinear one, to the texture unit's
    # sub-texel precision (hardware filters with as few as 8 bits of weight)
    radiance = env.radiance_at(scene.sky.environment.radiance, *env.direction_to_uv(dirs, 30.0))
    assert np.isclose(out[:, 2, :3], radiance, rtol=0.02, atol=1e-3).all(axis=1).mean() > 0.99


def test_plan_compiles_the_environment_only_where_the_sky_is_one(tmp_path) -> None:
    """features.plan_frame: an environment sky sets HAS_ENVIRONMENT and, unless
    environment_sampling is hemisphere, ENVIRONMENT_NEE; a constant sky sets neither."""
    scene = load_scene(TEST_SCENE)
    def flags(scene, **overrides) -> tuple[int, int, int]:
        defines = plan_frame(scene, dataclasses.replace(scene.settings, **overrides)
                             ).lighting_defines
        return defines["HAS_SKY"], defines["HAS_ENVIRONMENT"], defines["ENVIRONMENT_NEE"]

    scene = load_scene(TEST_SCENE)
    assert flags(scene) == (1, 1, 1)
    assert flags(scene, environment_sampling="hemisphere") == (1, 1, 0)
    reason = plan_frame(scene, scene.settings).effect("sky").reason
    assert "st_fagans_interior_512.exr: importance-sampled" in reason
    constant = load_scene(write_scene(tmp_path, SCENE.format(
        sky='type = "constant"\nradiance = [1, 1, 1]')))
    assert flags(constant) == (1, 0, 0)


def test_gpu_samples_follow_the_pdf(ctx, structured) -> None:
    """2^17 samples of the shader, binned by 4x4 pixel blocks (128 bins): chi-square below
    182.0, the 0.999 quantile for 127 degrees of freedom; none lands in a black pixel; the
    pdf reported with each is the mirror's at it; the same numbers give the mirror's
    directions."""
    scene, gpu = structured
    n = 1 << 17
    xi = np.random.default_rng(11).random((n, 2)).astype(np.float32)
    out = _run_kernel(ctx, gpu, xi, np.tile([0.0, 1.0, 0.0], (n, 1)))
    drawn = out[:, 1, 0] == 1.0
    assert drawn.all()
    dirs, reported = out[:, 0, :3], out[:, 0, 3]
    marginal, conditional = env.build_cdf(scene.sky.environment.radiance)
    h, w = conditional.shape
    u, v = env.direction_to_uv(dirs, 30.0)
    i, j = np.minimum((u * w).astype(int), w - 1), np.minimum((v * h).astype(int), h - 1)
    probability = env.bin_probabilities(marginal, conditional)
    assert (probability[j, i] > 0.0).all()
    blocks = np.bincount((j // 4) * (w // 4) + i // 4, minlength=(h // 4) * (w // 4))
    expected = probability.reshape(h // 4, 4, w // 4, 4).sum(axis=(1, 3)).ravel() * n
    used = expected > 0.0
    chi_square = float((((blocks - expected) ** 2)[used] / expected[used]).sum())
    assert chi_square < 182.0, chi_square
    mirror, mirror_pdf = env.sample(xi.astype(np.float64), marginal, conditional, 30.0)
    same = np.einsum("ij,ij->i", mirror, dirs) > 1 - 1e-6
    assert same.mean() > 0.999
    # fp32's sin(theta) near the poles: a few in 1e5 differ by up to 0.5%
    assert np.isclose(reported[same], mirror_pdf[same], rtol=1e-3).mean() > 0.9999
    np.testing.assert_allclose(reported[same], mirror_pdf[same], rtol=1e-2)


# --- rendered images

CONSTANT_L = 0.7
# A grey plane and sphere; bounces reach the environment too.
OBJECTS = """
[render]
size = [24, 16]
bounces = 1
encoding = "rgb"
precision = "fp32"
[camera]
position = [0.0, 0.8, 3.0]
target = [0.0, 0.3, 0.0]
fov = 45.0
[materials.grey]
albedo = [0.6, 0.6, 0.6]
[[meshes]]
primitive = "plane"
size = [2.0, 2.0]
material = "grey"
[[meshes]]
primitive = "sphere"
radius = 0.4
translate = [0.0, 0.4, 0.0]
material = "grey"
[sky]
{sky}
"""


def _converged_difference(a: np.ndarray, b: np.ndarray, tolerance: float) -> None:
    """Two independent converged renders agree: the mean of their per-pixel difference is
    within 4 of its standard errors, plus `tolerance` of the level."""
    diff = (a - b).astype(np.float64)
    standard_error = diff.std() / math.sqrt(diff.size)
    assert abs(diff.mean()) < 4 * standard_error + tolerance * abs(b.mean()), (
        a.mean(), b.mean(), standard_error)


def test_constant_environment_is_the_constant_sky(ctx, tmp_path) -> None:
    """An image of one colour L is the constant sky of radiance L: with the cosine rays
    alone (the same random numbers, the same paths) the image is the same to float
    rounding; with MIS, background pixels are equal to float rounding, lit pixels within
    noise (independent seeds); the exposure is the same."""
    _write_exr(tmp_path / "flat.exr", np.full((8, 16, 3), CONSTANT_L))
    constant = f'type = "constant"\nradiance = [{CONSTANT_L}, {CONSTANT_L}, {CONSTANT_L}]'
    environment = 'type = "environment"\nimage = "flat.exr"\nrotation = 45.0'
    sky_scene = load_scene(write_scene(tmp_path, OBJECTS.format(sky=constant), "a.toml"))
    env_scene = load_scene(write_scene(tmp_path, OBJECTS.format(sky=environment), "b.toml"))
    assert auto_exposure(sky_scene) == pytest.approx(auto_exposure(env_scene), rel=1e-6)
    settings = {"accumulate": True, "jitter": False, "frames": 64, "spp": 4}
    a = render_layers(ctx, sky_scene, seed=1, **settings)
    b = render_layers(ctx, env_scene, seed=2, **settings)
    background = a["mesh_id"][..., 0] < 0
    assert background.sum() >= 20 and (b["mesh_id"][..., 0] < 0).sum() == background.sum()
    np.testing.assert_allclose(b["beauty"][background], a["beauty"][background], rtol=1e-6)
    lit = ~background
    _converged_difference(b["irradiance"][lit][:, 1], a["irradiance"][lit][:, 1], 0.002)
    same_paths = render_layers(ctx, env_scene, seed=1, environment_sampling="hemisphere",
                               **settings)
    np.testing.assert_allclose(same_paths["beauty"], a["beauty"], rtol=1e-5, atol=1e-6)


def test_open_plane_converges_to_the_integral(ctx, tmp_path) -> None:
    """A plane facing up under St Fagans' interior (rotated), nothing above it: every pixel
    converges to the numpy integral of the bilinear radiance x cos over the upper hemisphere
    (app/environment.py irradiance), with MIS and with the cosine rays alone; measured
    (64 frames x 8 spp, 16x16): numpy G 3.1520, MIS 3.1559 +- 0.011, cosine 3.1506 +- 0.059."""
    image = (TEST_SCENE.parent / "../../../assets/hdri/st_fagans_interior_512.exr").resolve()
    text = OPEN_PLANE.format(image=json.dumps(str(image)))
    scene = load_scene(write_scene(tmp_path, text))
    expected = env.irradiance(scene.sky.environment.radiance, [0.0, 1.0, 0.0], 120.0)
    for sampling in ("mis", "hemisphere"):
        layers = render_layers(ctx, scene, accumulate=True, jitter=False, frames=64, spp=8,
                               environment_sampling=sampling, seed=1)
        assert (layers["mesh_id"] == 0).all()
        pixels = layers["irradiance"][..., :3].reshape(-1, 3).astype(np.float64)
        standard_error = pixels.std(axis=0) / math.sqrt(len(pixels))
        assert (np.abs(pixels.mean(axis=0) - expected)
                < 4 * standard_error + 0.002 * expected).all(), (sampling, pixels.mean(axis=0),
                                                                 expected, standard_error)


OPEN_PLANE = """
[render]
size = [16, 16]
bounces = 0
encoding = "rgb"
precision = "fp32"
[camera]
position = [0.0, 3.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 20.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [6.0, 6.0]
material = "grey"
[sky]
type = "environment"
image = {image}
rotation = 120.0
"""


def test_importance_sampling_converges_to_the_hemisphere_rays_image(ctx) -> None:
    """tests/data/scenes/environment.toml (a sphere on a plane in St Fagans' interior, with
    bright windows; one bounce): MIS with the environment's CDF and the cosine rays alone
    converge to the same image, on the plane and on the sphere; one frame of MIS is far
    less noisy (measured at 4 spp, the std of two seeds' difference in green: 2.0 against
    9.9)."""
    settings = {"accumulate": True, "jitter": False, "frames": 48, "spp": 4}
    mis = render_layers(ctx, TEST_SCENE, environment_sampling="mis", seed=1, **settings)
    cosine = render_layers(ctx, TEST_SCENE, environment_sampling="hemisphere", seed=2,
                           **settings)
    mesh = mis["mesh_id"][..., 0]
    np.testing.assert_array_equal(mesh, cosine["mesh_id"][..., 0])
    for surface in (0, 1):  # the plane, the sphere
        region = mesh == surface
        assert region.sum() >= 100
        _converged_difference(mis["irradiance"][region][:, 1],
                              cosine["irradiance"][region][:, 1], 0.01)
    one = {"frames": 1, "spp": 4, "denoise": "none"}
    noise = {}
    for sampling in ("mis", "hemisphere"):
        a, b = (render_layers(ctx, TEST_SCENE, environment_sampling=sampling, seed=seed,
                              **one)["irradiance"][..., 1] for seed in (3, 4))
        noise[sampling] = float(np.std((a - b)[mesh >= 0]))
    assert noise["mis"] < 0.5 * noise["hemisphere"], noise


@pytest.mark.parametrize("sampling", ["uniform", "guided", "guided_histogram"])
def test_importance_sampling_with_other_hemisphere_strategies_converges(ctx, sampling) -> None:
    """The MIS weights use the full pdf of whichever strategy --sampling selects (for guided,
    the mixture of its lobe and cosine; for guided_histogram, its bins'): with uniform or
    guided hemisphere rays the image is still the cosine rays' alone
    (tests/data/scenes/environment.toml)."""
    settings = {"accumulate": True, "jitter": False, "frames": 48, "spp": 4}
    mis = render_layers(ctx, TEST_SCENE, environment_sampling="mis", sampling=sampling,
                        seed=5, **settings)
    cosine = render_layers(ctx, TEST_SCENE, environment_sampling="hemisphere", seed=6,
                           **settings)
    mesh = mis["mesh_id"][..., 0]
    for surface in (0, 1):  # the plane, the sphere
        region = mesh == surface
        _converged_difference(mis["irradiance"][region][:, 1],
                              cosine["irradiance"][region][:, 1], 0.01)
