"""glTF 2.0 scenes (app/gltf.py): materials, textures (sRGB base colour, linear normal map),
node transforms, camera, lights, and one-line errors for bad files. Every file is built
here (tests/gltf_files.py), so each expected value follows from what the test wrote."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from app.cli import main
from app.output import read_exr
from app.paths import shipped_scene
from app.scene import SceneError, load_scene
from app.shared import srgb_to_linear
from tests.gltf_files import GltfFile, png_bytes
from tests.helpers import render_layers, write_scene


def _flat_quad(path, **material):
    """A 3 x 3 quad at the origin with one material (None: none)."""
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(3.0, None if material is None else gltf.material(**material)))
    return gltf.write(path)


# A camera straight above the file's meshes, a sun straight down, no sky.
TOP_DOWN = """
[render]
size = [32, 32]
bounces = 0
[camera]
position = [0.0, 3.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 40.0
[[meshes]]
file = "{file}"
[sun]
direction = [0.0, 1.0, 0.0]
irradiance = [1.0, 1.0, 1.0]
"""


def test_base_colour_is_factor_times_srgb_texture(ctx, tmp_path) -> None:
    """sRGB 188 is linear 0.5029; x the factor 0.5 (red), metallic 0: albedo 0.2514."""
    gltf = GltfFile()
    pixels = np.zeros((8, 8, 3), np.uint8)
    pixels[..., 0] = 188
    material = gltf.material(pbrMetallicRoughness={
        "baseColorTexture": {"index": gltf.texture(pixels)},
        "baseColorFactor": [0.5, 1.0, 1.0, 1.0], "metallicFactor": 0.0})
    gltf.node(mesh=gltf.quad(3.0, material))
    gltf.write(tmp_path / "quad.glb")
    layers = render_layers(ctx, write_scene(tmp_path, TOP_DOWN.format(file="quad.glb")))
    assert (layers["mesh_id"][..., 0] >= 0).all()
    np.testing.assert_allclose(layers["albedo"][..., 0], 0.5 * 0.5029, atol=0.003)
    assert np.abs(layers["albedo"][..., 1:]).max() < 1e-3


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_normal_texture_is_linear_and_tilts_the_lighting(ctx, tmp_path, scale) -> None:
    """A tangent-space normal tilted 45 degrees, stored linearly (as glTF says): with the
    sun straight above, irradiance = cos(tilt), where normalTexture.scale shrinks the
    tilt to atan(scale). Read as sRGB, the texel would tilt the normal otherwise."""
    gltf = GltfFile()
    tilted = np.array([math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)])
    normal = np.tile(((tilted * 0.5 + 0.5) * 255 + 0.5).astype(np.uint8), (8, 8, 1))
    material = gltf.material(pbrMetallicRoughness={"metallicFactor": 0.0},
                             normalTexture={"index": gltf.texture(normal), "scale": scale})
    gltf.node(mesh=gltf.quad(3.0, material))
    gltf.write(tmp_path / "bumpy.gltf")
    layers = render_layers(ctx, write_scene(tmp_path, TOP_DOWN.format(file="bumpy.gltf")))
    expected = math.cos(math.atan(scale))
    cosine = np.sum(layers["normal"] * layers["normal_geometric"], axis=-1)
    np.testing.assert_allclose(cosine, expected, atol=0.02)
    np.testing.assert_allclose(layers["irradiance"][..., 1], expected, rtol=0.03)


def test_metallic_darkens_the_albedo(tmp_path) -> None:
    """albedo = baseColor x (1 - metallic); a metallicRoughnessTexture's blue channel
    (metal) scales metallic per texel, baked into the albedo texture in linear space."""
    scene = load_scene(_flat_quad(tmp_path / "m.glb", pbrMetallicRoughness={
        "baseColorFactor": [0.8, 0.6, 0.4, 1.0], "metallicFactor": 0.25}))
    np.testing.assert_allclose(scene.materials[0].albedo, [0.6, 0.45, 0.3], rtol=1e-6)

    gltf = GltfFile()
    metal = np.zeros((4, 4, 3), np.uint8)
    metal[:, 2:, 2] = 255  # right half metal
    material = gltf.material(pbrMetallicRoughness={
        "metallicRoughnessTexture": {"index": gltf.texture(metal)}, "metallicFactor": 0.5})
    gltf.node(mesh=gltf.quad(1.0, material))
    texture = load_scene(gltf.write(tmp_path / "t.glb")).materials[0].albedo_texture
    linear = srgb_to_linear(np.asarray(texture.image, np.float64)[..., :3] / 255.0)
    np.testing.assert_allclose(linear[:, :2], 1.0, atol=0.01)
    np.testing.assert_allclose(linear[:, 2:], 0.5, atol=0.01)


def test_node_hierarchy_places_mesh_and_camera(tmp_path) -> None:
    """parent (translation (1, 0, 0), scale 2) > child (90 degrees about y) > quad: the
    quad corner (0.5, 0, -0.5) goes to rotate (-0.5, 0, -0.5), scale (-1, 0, -1),
    translate (0, 0, -1). The camera's node (under the parent, as a column-major matrix
    translating by (0, 1, 5)) sits at (1, 2, 10) looking down -z, yfov 0.5 rad."""
    gltf = GltfFile()
    mesh = gltf.quad(1.0)
    s = math.sqrt(0.5)
    child = gltf.node(root=False, mesh=mesh, rotation=[0.0, s, 0.0, s])
    camera = gltf.node(root=False, camera=0,
                       matrix=[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 1, 5, 1])
    gltf.node(translation=[1.0, 0.0, 0.0], scale=[2.0, 2.0, 2.0], children=[child, camera])
    gltf.header["cameras"] = [{"type": "perspective",
                               "perspective": {"yfov": 0.5, "znear": 0.1, "zfar": 50.0}}]
    scene = load_scene(gltf.write(tmp_path / "nodes.gltf"))
    (placed,) = scene.meshes
    corners = {tuple(np.round(p, 5)) for p in placed.positions}
    assert corners == {(0.0, 0.0, -1.0), (2.0, 0.0, -1.0), (2.0, 0.0, 1.0), (0.0, 0.0, 1.0)}
    np.testing.assert_allclose(placed.normals, np.tile([0.0, 1.0, 0.0], (4, 1)), atol=1e-6)
    np.testing.assert_allclose(scene.camera.position, [1.0, 2.0, 10.0], atol=1e-6)
    np.testing.assert_allclose(scene.camera.target - scene.camera.position, [0, 0, -1],
                               atol=1e-6)
    assert scene.camera.fov_y_deg == pytest.approx(math.degrees(0.5))
    assert (scene.camera.near, scene.camera.far) == (pytest.approx(0.1), pytest.approx(50.0))


def test_texcoord_set_and_texture_transform(tmp_path) -> None:
    """A texture on TEXCOORD_1 with KHR_texture_transform (scale 2, offset (0.5, 0)): the
    mesh's UVs are TEXCOORD_1's, transformed, with v flipped to GL's v up."""
    gltf = GltfFile()
    transform = {"KHR_texture_transform": {"offset": [0.5, 0.0], "scale": [2.0, 2.0]}}
    material = gltf.material(pbrMetallicRoughness={"baseColorTexture": {
        "index": gltf.texture(np.full((2, 2, 3), 200, np.uint8)), "texCoord": 1,
        "extensions": transform}})
    second = gltf.accessor(np.array([[0.0, 0.0], [0.25, 0.0], [0.25, 0.25], [0.0, 0.25]]),
                           "VEC2")
    mesh = gltf.quad(1.0, material)
    gltf.header["meshes"][mesh]["primitives"][0]["attributes"]["TEXCOORD_1"] = second
    gltf.node(mesh=mesh)
    gltf.header["extensionsUsed"] = ["KHR_texture_transform"]
    uvs = load_scene(gltf.write(tmp_path / "uv.glb")).meshes[0].uvs
    expected = np.array([[0.5, 1.0], [1.0, 1.0], [1.0, 0.5], [0.5, 0.5]])
    assert {tuple(uv) for uv in np.round(uvs, 5)} == {tuple(uv) for uv in expected}


def test_lights_punctual(tmp_path) -> None:
    """A directional light (its node turned to shine straight down) is the sun, with
    irradiance colour x intensity; a point light a small sphere of intensity (colour x
    intensity) = radiance x pi r^2; a spot light is refused in one line."""
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(10.0))
    s = math.sqrt(0.5)
    gltf.node(rotation=[-s, 0.0, 0.0, s],  # -90 degrees about x: -z turns to -y
              extensions={"KHR_lights_punctual": {"light": gltf.light(
                  type="directional", color=[1.0, 0.5, 0.5], intensity=3.0)}})
    gltf.node(translation=[0.0, 2.0, 0.0], extensions={"KHR_lights_punctual": {
        "light": gltf.light(type="point", intensity=10.0)}})
    scene = load_scene(gltf.write(tmp_path / "lights.glb"))
    np.testing.assert_allclose(scene.sun.direction, [0.0, 1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(scene.sun.irradiance, [3.0, 1.5, 1.5])
    (sphere,) = scene.sphere_lights
    np.testing.assert_allclose(sphere.center, [0.0, 2.0, 0.0])
    np.testing.assert_allclose(sphere.radiance * math.pi * sphere.radius ** 2, 10.0, rtol=1e-5)

    gltf.node(extensions={"KHR_lights_punctual": {"light": gltf.light(type="spot")}})
    with pytest.raises(SceneError, match=r"lights\.glb: KHR_lights_punctual\.lights\[2\]: "
                                         r"a spot light"):
        load_scene(gltf.write(tmp_path / "lights.glb"))
    # As a TOML mesh the file's lights are not read: the TOML's are the scene's.
    in_toml = load_scene(write_scene(tmp_path, TOP_DOWN.format(file="lights.glb")))
    assert not in_toml.sphere_lights and in_toml.sun.irradiance.tolist() == [1.0, 1.0, 1.0]


def test_toml_material_overrides_the_file_and_a_file_alone_has_camera_and_sky(tmp_path):
    path = _flat_quad(tmp_path / "quad.glb", pbrMetallicRoughness={"metallicFactor": 0.0})
    alone = load_scene(path)
    assert alone.sky is not None and alone.camera is not None
    # The framing camera sees the whole quad: every corner within its field of view.
    view = alone.camera.target - alone.camera.position
    for corner in alone.meshes[0].positions:
        to_corner = corner - alone.camera.position
        cosine = view @ to_corner / np.linalg.norm(view) / np.linalg.norm(to_corner)
        assert math.degrees(math.acos(cosine)) < alone.camera.fov_y_deg / 2
    toml = TOP_DOWN.format(file="quad.glb").replace(
        'file = "quad.glb"', 'file = "quad.glb"\nmaterial = "red"\ntranslate = [0, 1, 0]')
    scene = load_scene(write_scene(tmp_path, toml + "[materials.red]\nalbedo = [1, 0, 0]\n"))
    assert [m.name for m in scene.materials] == ["red"]
    assert scene.meshes[0].transform.matrix_at(0.0)[1, 3] == 1.0


EMITTER = """
[render]
size = [16, 16]
bounces = 0
encoding = "rgb"
[camera]
position = [0.0, 3.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 50.0
[materials.floor]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [4.0, 4.0]
material = "floor"
[[meshes]]
file = "emitter.glb"
"""


def _emitter(tmp_path, gltf: GltfFile, **material) -> None:
    """emitter.glb: a 1 x 1 quad at y = 1 facing down, with `material`."""
    gltf.node(mesh=gltf.quad(1.0, gltf.material(**material), height=1.0, facing=-1.0))
    gltf.write(tmp_path / "emitter.glb")


def _render_emitter(ctx, tmp_path) -> tuple[float, dict[str, np.ndarray]]:
    """Converged irradiance (green) on the floor in view, and the layers."""
    layers = render_layers(ctx, write_scene(tmp_path, EMITTER), accumulate=True, frames=16,
                           spp=4, jitter=False)
    floor = layers["mesh_id"][..., 0] == 0
    return float(layers["irradiance"][..., 1][floor].mean()), layers


def test_emissive_material_lights_its_neighbour(ctx, tmp_path) -> None:
    """An emissive glTF quad lights the floor below through the emissive-mesh path; not
    emitting, it leaves the floor black. emissiveFactor 1 x emissive_strength 4 x an
    emissiveTexture white on its left half (u < 0.5: x < 0), black on its right: the
    camera sees 4 and 0 (the quad's albedo is 0: metallic by default), and rays see the
    texture's mean, so the floor gets what a uniform emission of 2 gives it."""
    gltf = GltfFile()
    halves = np.zeros((4, 4, 3), np.uint8)
    halves[:, :2] = 255
    texture = gltf.texture(halves)
    _emitter(tmp_path, gltf, emissiveFactor=[1.0, 1.0, 1.0], emissiveTexture={"index": texture},
             extensions={"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}})
    material = load_scene(write_scene(tmp_path, EMITTER)).materials[1]
    np.testing.assert_allclose(material.emission, 4.0)
    assert material.emission_texture is not None
    textured, layers = _render_emitter(ctx, tmp_path)
    emitter, x = layers["mesh_id"][..., 0] == 1, layers["position"][..., 0]
    beauty = layers["beauty"][..., 1]
    # Between texel centres of one colour (u 0.125..0.375 white, 0.625..0.875 black):
    # elsewhere filtering blends the 4 x 4 texture's columns, the edges wrapping around.
    white = emitter & (x > -0.36) & (x < -0.14)
    black = emitter & (x > 0.14) & (x < 0.36)
    assert white.sum() >= 8 and black.sum() >= 8
    np.testing.assert_allclose(beauty[white], 4.0, rtol=0.02)
    np.testing.assert_allclose(beauty[black], 0.0, atol=0.02)
    _emitter(tmp_path, GltfFile(), emissiveFactor=[2.0, 2.0, 2.0])
    uniform, _ = _render_emitter(ctx, tmp_path)
    _emitter(tmp_path, GltfFile(), emissiveFactor=[0.0, 0.0, 0.0])
    dark, _ = _render_emitter(ctx, tmp_path)
    assert dark == 0.0 and textured > 0.1, (textured, dark)
    np.testing.assert_allclose(textured, uniform, rtol=1e-3)


# A camera straight above looks down through a glTF quad at y = 1 onto a floor; the sun is
# straight above too. The quad's base colour texture is transparent on its left half.
MASKED = """
[render]
size = [32, 32]
bounces = 0
encoding = "rgb"
[camera]
position = [0.0, 3.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 40.0
[materials.floor]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [6.0, 6.0]
material = "floor"
[[meshes]]
file = "masked.glb"
translate = [0.0, 1.0, 0.0]
[sun]
direction = [0.0, 1.0, 0.0]
irradiance = [1.0, 1.0, 1.0]
"""


@pytest.mark.parametrize("mode", ["MASK", "OPAQUE"])
def test_alpha_mask_cut_out_lets_light_through(ctx, tmp_path, mode) -> None:
    """alphaMode MASK: where the texture's alpha (0.2 x the factor's 1) is below the
    cutoff 0.5, the camera sees the floor (the G-buffer discards the quad there) and
    sunlight reaches it there (its shadow ray passes through the hole: blocked, the
    irradiance would be 0). OPAQUE, the same file: no hole anywhere."""
    gltf = GltfFile()
    pixels = np.full((8, 8, 4), 255, np.uint8)
    pixels[:, :4, 3] = 51  # alpha 0.2
    material = gltf.material(alphaMode=mode, alphaCutoff=0.5, pbrMetallicRoughness={
        "baseColorTexture": {"index": gltf.texture(pixels)}, "metallicFactor": 0.0})
    gltf.node(mesh=gltf.quad(1.6, material))
    gltf.write(tmp_path / "masked.glb")
    layers = render_layers(ctx, write_scene(tmp_path, MASKED), accumulate=True, frames=4)
    mesh_id, x = layers["mesh_id"][..., 0], layers["position"][..., 0]
    on_floor = mesh_id == 0
    # Floor pixels under the quad (which spans |x|, |z| < 0.8), away from its edges.
    z = layers["position"][..., 2]
    under = on_floor & (np.abs(x) < 0.7) & (np.abs(x) > 0.1) & (np.abs(z) < 0.7)
    hole, solid = under & (x < 0), under & (x > 0)
    irradiance = layers["irradiance"][..., 1]
    if mode == "MASK":
        assert hole.sum() > 20 and not solid.any()  # seen through the hole only
        np.testing.assert_allclose(irradiance[hole], 1.0, rtol=0.02)
        assert (mesh_id[np.abs(x) < 0.7] >= 0).all()
    else:
        assert not under.any()  # the quad hides the floor under it


# --- bad files: one line naming the file and the key


def _error(path) -> str:
    with pytest.raises(SceneError) as caught:
        load_scene(path)
    message = str(caught.value)
    assert "\n" not in message and message.startswith(str(path)), message
    return message


def test_missing_buffer(tmp_path) -> None:
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(1.0))
    path = gltf.write(tmp_path / "a.gltf")
    header = json.loads(path.read_text())
    header["buffers"][0]["uri"] = "gone.bin"
    path.write_text(json.dumps(header))
    assert "buffers[0]: missing file gone.bin" in _error(path)
    header["buffers"][0].pop("uri")
    path.write_text(json.dumps(header))
    assert "buffers[0]: no uri" in _error(path) and "missing buffer" in _error(path)


def test_missing_and_broken_images(tmp_path) -> None:
    gltf = GltfFile()
    texture = gltf.texture(np.zeros((2, 2, 3), np.uint8), uri="albedo.png")
    gltf.node(mesh=gltf.quad(1.0, gltf.material(
        pbrMetallicRoughness={"baseColorTexture": {"index": texture}})))
    path = gltf.write(tmp_path / "a.glb")
    assert "images[0]: missing file albedo.png" in _error(path)
    (tmp_path / "albedo.png").write_bytes(png_bytes(np.zeros((2, 2, 3), np.uint8))[:20])
    assert "images[0]: cannot read the image albedo.png" in _error(path)


def test_primitive_mode_other_than_triangles(tmp_path) -> None:
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(1.0, mode=1))
    message = _error(gltf.write(tmp_path / "a.glb"))
    assert "meshes[0].primitives[0].mode: 1 (LINES): only triangles" in message


def test_unsupported_required_extension(tmp_path) -> None:
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(1.0))
    gltf.header["extensionsRequired"] = ["KHR_texture_transform", "KHR_draco_mesh_compression"]
    message = _error(gltf.write(tmp_path / "a.glb"))
    assert "extensionsRequired: the file requires KHR_draco_mesh_compression," in message


def test_bad_file_in_a_toml_names_the_toml_key(tmp_path) -> None:
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(1.0, mode=0))
    gltf.write(tmp_path / "quad.glb")
    with pytest.raises(SceneError, match=r"scene\.toml: meshes\[0\]\.file: quad\.glb: "
                                         r"meshes\[0\]\.primitives\[0\]\.mode: 0 \(POINTS\)"):
        load_scene(write_scene(tmp_path, TOP_DOWN.format(file="quad.glb")))


# --- the command line


def test_render_a_glb_without_toml(ctx, tmp_path) -> None:
    path = _flat_quad(tmp_path / "quad.glb", pbrMetallicRoughness={"metallicFactor": 0.0})
    out = tmp_path / "quad.exr"
    assert main(["render", str(path), "-o", str(out), "--size", "16x16", "--frames", "1",
                 "--quiet"]) == 0
    channels = read_exr(out)
    # The framing camera sees the quad in the middle; the default sky lights it.
    (mesh_id,) = [c for name, c in channels.items() if name.startswith("mesh_id.")]
    assert mesh_id[8, 8] == 0 and channels["R"][8, 8] > 0.0


def test_render_a_bad_glb_is_one_line(capsys, tmp_path) -> None:
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(1.0, mode=1))
    path = gltf.write(tmp_path / "lines.glb")
    assert main(["render", str(path), "-o", str(tmp_path / "x.exr")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("tlight: error: ") and "lines.glb" in line and "LINES" in line


def test_shipped_gltf_scenes_keep_their_materials() -> None:
    """helmet and truck take their materials from the glTF files (textures, the helmet's
    normal map and emission); spot is an OBJ with a TOML texture."""
    helmet = load_scene(shipped_scene("helmet"))
    assert helmet.has_albedo_textures and helmet.has_normal_maps
    assert helmet.has_emissive_meshes
    truck = load_scene(shipped_scene("truck"))
    assert [m.name for m in truck.materials] == ["ground", "truck", "glass", "window_trim",
                                                 "wheels"]
    assert len(truck.meshes) == 1 + 5  # the ground, the body's 3 primitives, 2 wheel pairs
    spot = load_scene(shipped_scene("spot"))
    assert spot.has_albedo_textures and spot.quad_lights


BOTTOM_UP = TOP_DOWN.replace("position = [0.0, 3.0, 0.001]", "position = [0.0, -3.0, 0.001]")


@pytest.mark.parametrize(("double_sided", "scale_y"), [(False, 1.0), (True, 1.0),
                                                      (False, -1.0)])
def test_single_sided_material_hides_its_back_faces(ctx, tmp_path, double_sided: bool,
                                                    scale_y: float) -> None:
    """doubleSided false (glTF's default): the G-buffer culls the quad's back faces, so the
    camera below the quad (its front faces +y) sees nothing; doubleSided true draws it. A
    mirroring node (scale y = -1) turns the quad's front faces down: then the camera below
    sees them."""
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(1.0, gltf.material(doubleSided=double_sided)),
              scale=[1.0, scale_y, 1.0])
    path = gltf.write(tmp_path / "quad.gltf")
    layers = render_layers(ctx, write_scene(tmp_path, BOTTOM_UP.format(file=path.name)))
    covered = (layers["mesh_id"][..., 0] >= 0).mean()
    assert covered > 0.05 if (double_sided or scale_y < 0) else covered == 0.0
