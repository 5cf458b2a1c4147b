"""The scene format: shipped scenes, one test per kind of bad input, animation sampling.

No GL needed. Bad scenes are written from Python dicts by a small TOML writer, so each
case states only what it breaks.
"""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from app import primitives
from app.paths import SCENE_DIR, SHIPPED_SCENES, shipped_scene
from app.scene import Camera, Keyframe, Scene, SceneError, Transform, load_scene
from app.settings import RenderSettings, settings_from_table

# --- writing scenes


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)  # repr spells nan, inf and -inf as TOML does
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"


def write_scene(directory: Path, document: dict[str, Any], name: str = "bad.toml") -> Path:
    path = directory / name
    path.write_text("".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in document.items()),
                    encoding="utf-8")
    return path


def base_document() -> dict[str, Any]:
    """A valid scene using every feature that needs no file beside it."""
    return {
        "render": {"size": [64, 48], "spp": 2, "bounces": 1, "seed": 3, "frames": 2,
                   "fps": 24.0, "exposure": 1.5, "projection": "quarter", "precision": "fp32"},
        "camera": {"position": [0, 1, 5], "target": [0, 1, 0], "up": [0, 1, 0], "fov": 40.0,
                   "near": 0.1, "far": 50.0,
                   "keyframes": [{"time": 0.0, "position": [0, 1, 5]},
                                 {"time": 1.0, "position": [5, 1, 0], "target": [0, 0.5, 0]}]},
        "materials": {
            "white": {"albedo": [0.7, 0.7, 0.7]},
            "glow": {"albedo": [0.1, 0.1, 0.1], "emission": [2, 2, 2],
                     "normal_map": {"type": "bumps", "frequency": 8.0, "strength": 0.8}},
        },
        "meshes": [
            {"primitive": "plane", "size": [4, 4], "material": "white"},
            {"primitive": "box", "size": [1, 2, 1], "material": "white",
             "translate": [0, 1, 0], "rotate": [0, 45, 0], "scale": [1, 1, 1]},
            {"primitive": "sphere", "radius": 0.5, "subdivisions": 8, "material": "glow",
             "keyframes": [{"time": 0.0, "translate": [0, 2, 0]},
                           {"time": 2.0, "translate": [1, 2, 0], "scale": 2.0}]},
        ],
        "lights": [
            {"type": "sphere", "center": [1, 3, 1], "radius": 0.1, "radiance": [10, 10, 10]},
            {"type": "quad", "corner": [0, 3, 0], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1],
             "radiance": [5, 5, 5]},
        ],
        "sun": {"direction": [0, 2, 0], "irradiance": [3, 3, 2.8], "angular_radius": 0.5},
        "sky": {"type": "gradient", "zenith": [0.2, 0.3, 0.6], "horizon": [0.5, 0.5, 0.5],
                "ground": [0.1, 0.1, 0.1]},
    }


def scene_error(path: Path) -> str:
    """The message load_scene raises for `path`, checked to be one line naming the file."""
    with pytest.raises(SceneError) as caught:
        load_scene(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    return message


def write_mesh_scene(directory: Path, mesh_file: str, mesh_text: str | bytes) -> Path:
    """The base scene with its first mesh read from `mesh_file`, written beside it."""
    mesh_path = directory / mesh_file
    if isinstance(mesh_text, bytes):
        mesh_path.write_bytes(mesh_text)
    else:
        mesh_path.write_text(mesh_text)
    document = base_document()
    document["meshes"][0] = {"file": mesh_file, "material": "white"}
    return write_scene(directory, document)


# --- shipped scenes


@pytest.fixture(scope="module")
def shipped() -> dict[str, Scene]:
    return {name: load_scene(shipped_scene(name)) for name in SHIPPED_SCENES}


def test_the_registry_is_the_scene_folder(shipped: dict[str, Scene]) -> None:
    """SHIPPED_SCENES names every .toml in assets/scenes, and each is tested below."""
    assert sorted(p.stem for p in SCENE_DIR.glob("*.toml")) == sorted(SHIPPED_SCENES)
    assert len(set(SHIPPED_SCENES)) == len(SHIPPED_SCENES)
    with pytest.raises(ValueError, match="not a shipped scene"):
        shipped_scene("nope")


def test_cornell_box(shipped: dict[str, Scene]) -> None:
    scene = shipped["cornell"]
    assert scene.triangle_count == 36
    assert [m.name for m in scene.materials] == ["white", "red", "green"]
    assert not scene.sphere_lights and scene.sun is None and scene.sky is None
    (light,) = scene.quad_lights
    normal = np.cross(light.edge_u, light.edge_v)
    assert normal[1] < 0 and np.allclose(normal[[0, 2]], 0)  # faces down
    np.testing.assert_allclose(light.radiance, [18.387, 10.9873, 2.75357])
    assert 0.548 < light.corner[1] < 0.5488  # just below the ceiling
    corners = np.concatenate([world_positions(m, 0.0) for m in scene.meshes])
    np.testing.assert_allclose(corners.min(axis=0), [0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(corners.max(axis=0), [0.556, 0.5488, 0.5592], atol=1e-6)
    assert scene.camera.fov_y_deg == pytest.approx(39.3077)
    assert scene.settings.bounces == 2 and not scene.animated


def test_sponza(shipped: dict[str, Scene]) -> None:
    scene = shipped["sponza"]
    assert 66_000 < scene.triangle_count <= 66_454  # one zero-area face is dropped
    assert scene.sun is not None and scene.sky is not None and scene.sky.kind == "gradient"
    assert scene.sun.direction[1] > 0.9  # steep enough to reach the courtyard floor
    assert not scene.has_area_lights and scene.settings.bounces == 1
    (mesh,) = scene.meshes
    assert mesh.uvs is not None and mesh.uvs.shape == (len(mesh.positions), 2)
    low, high = world_positions(mesh, 0.0).min(axis=0), world_positions(mesh, 0.0).max(axis=0)
    assert np.all(low < scene.camera.position) and np.all(scene.camera.position < high)


def test_normalmap_scene(shipped: dict[str, Scene]) -> None:
    scene = shipped["normalmap"]
    assert scene.has_normal_maps and scene.settings.bounces == 1
    floor = scene.materials[scene.meshes[0].material].normal_map
    assert floor is not None and floor.kind == "bumps" and floor.frequency > 1
    (light,) = scene.sphere_lights
    assert light.center[1] < 1.0  # low, for grazing light over the bumps
    assert scene.sky is not None and scene.sky.kind == "constant"
    assert scene.triangle_count == 2 + 6320


def test_animated_scene(shipped: dict[str, Scene]) -> None:
    scene = shipped["animated"]
    assert scene.animated and scene.camera.animated and len(scene.camera.keyframes) == 5
    assert scene.camera.keyframes[-1].time == 2.0 and scene.settings.fps == 30.0
    assert scene.settings.bounces == 0 and scene.sun is not None and scene.sky is not None
    assert scene.triangle_count == 2 + 16301
    bunny = world_positions(scene.meshes[1], 0.0)
    assert bunny[:, 1].min() == pytest.approx(0.0, abs=1e-3)  # stands on the floor
    start, end = scene.camera.at(0.0)[0], scene.camera.at(2.0)[0]
    angle = math.degrees(math.atan2(np.cross(start, end)[1], np.dot(start[[0, 2]], end[[0, 2]])))
    assert abs(angle) > 90  # orbits part way round


def test_shipped_meshes_have_unit_normals(shipped: dict[str, Scene]) -> None:
    for scene in shipped.values():
        for mesh in scene.meshes:
            assert mesh.indices.dtype == np.uint32 and mesh.positions.dtype == np.float32
            assert mesh.indices.max() < len(mesh.positions)
            np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)


def world_positions(mesh: Any, time: float) -> np.ndarray:
    matrix = mesh.transform.matrix_at(time)
    return mesh.positions @ matrix[:3, :3].T + matrix[:3, 3]


# --- primitives


@pytest.mark.parametrize("geometry", [primitives.plane(2, 3), primitives.box(np.array([1, 2, 3])),
                                      primitives.sphere(1.5, 6)], ids=["plane", "box", "sphere"])
def test_primitives_wind_counter_clockwise_around_their_normals(geometry: Any) -> None:
    corners = geometry.positions[geometry.indices].astype(np.float64)
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert np.linalg.norm(face_normals, axis=1).min() > 1e-6  # no zero-area faces
    vertex_normals = geometry.normals[geometry.indices].sum(axis=1)
    assert np.all(np.einsum("ij,ij->i", face_normals, vertex_normals) > 0)
    assert geometry.uvs.min() == 0.0 and geometry.uvs.max() == 1.0


def test_plane_faces_up() -> None:
    plane = primitives.plane(2, 3)
    np.testing.assert_allclose(plane.normals, [[0, 1, 0]] * 4)
    np.testing.assert_allclose(np.ptp(plane.positions, axis=0), [2, 0, 3])


# --- a valid scene, and the settings table


def test_base_document_loads(tmp_path: Path) -> None:
    scene = load_scene(write_scene(tmp_path, base_document()))
    assert scene.settings == RenderSettings(width=64, height=48, spp=2, bounces=1, seed=3,
                                            frames=2, fps=24.0, exposure=1.5,
                                            projection="quarter", precision="fp32")
    assert scene.has_area_lights and scene.has_emissive_meshes and scene.has_normal_maps
    assert scene.animated and len(scene.quad_lights) == 1 and len(scene.sphere_lights) == 1
    assert scene.sun is not None
    np.testing.assert_allclose(scene.sun.direction, [0, 1, 0])  # normalised
    assert scene.sun.angular_radius_deg == 0.5


def test_settings_defaults_and_size() -> None:
    assert settings_from_table({}, "render") == RenderSettings()
    assert RenderSettings().exposure is None
    settings = settings_from_table({"size": [320, 200], "fps": 60}, "render")
    assert (settings.width, settings.height, settings.fps) == (320, 200, 60.0)
    assert isinstance(settings.fps, float)


def test_scene_error_message_format(tmp_path: Path) -> None:
    document = base_document()
    document["meshes"][2]["scale"] = 0
    path = write_scene(tmp_path, document, "cornell.toml")
    assert scene_error(path) == (f"{path}: meshes[2].scale: "
                                 "expected a positive number or 3 positive numbers, got 0")


# --- bad input, one case per kind of problem


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """A change to the base document: set the value at a key path like 'meshes[0].scale'."""
    def change(document: dict[str, Any]) -> None:
        *parents, last = re.findall(r"[^.\[\]]+", path)
        node: Any = document
        for part in parents:
            node = node[int(part)] if part.isdigit() else node[part]
        node[int(last) if last.isdigit() else last] = value
    return change


def _delete(path: str) -> Callable[[dict[str, Any]], None]:
    def change(document: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = document
        for part in parents:
            node = node[part]
        del node[last]
    return change


NAN, INF = float("nan"), float("inf")

BAD_INPUT = {
    # id: (change, expected message after '<file>: ')
    "unknown top-level key": (_set("lihgts", []), "lihgts: unknown key; allowed keys: render, "
                              "camera, materials, meshes, lights, sun, sky"),
    "unknown material key": (_set("materials.white.albdo", [1, 1, 1]),
                             "materials.white.albdo: unknown key; allowed keys: albedo, "
                             "emission, albedo_texture, normal_map"),
    "unknown mesh key": (_set("meshes[0].colour", "red"), "meshes[0].colour: unknown key"),
    "unknown keyframe key": (_set("camera.keyframes[0].fov", 30), "camera.keyframes[0].fov: "
                             "unknown key; allowed keys: time, position, target"),
    "unknown render key": (_set("render.samples", 4), "render.samples: unknown key"),
    "unknown normal map key": (_set("materials.glow.normal_map.texture", "n.png"),
                               "materials.glow.normal_map.texture: unknown key; allowed keys: "
                               "type, frequency, strength"),
    "missing camera": (_delete("camera"), "camera: missing required key; expected a table"),
    "missing key": (_delete("camera.fov"), "camera.fov: missing required key; "
                    "expected a number in (0, 180)"),
    "missing meshes": (_delete("meshes"), "meshes: missing required key"),
    "no meshes": (_set("meshes", []), "meshes: expected at least one entry"),
    "missing bump frequency": (_delete("materials.glow.normal_map.frequency"),
                               "materials.glow.normal_map.frequency: missing required key"),
    "string for number": (_set("camera.fov", "40"),
                          'camera.fov: expected a number in (0, 180), got "40"'),
    "bool for number": (_set("render.spp", True), "render.spp: expected an integer >= 1, "
                        "got true"),
    "bool in vector": (_set("camera.position", [0, True, 5]),
                       "camera.position: expected 3 numbers, got [0, true, 5]"),
    "float for integer": (_set("render.bounces", 1.5),
                          "render.bounces: expected an integer in [0, 4], got 1.5"),
    "unknown precision": (_set("render.precision", "fp64"),
                          'render.precision: expected "fp16" or "fp32", got "fp64"'),
    "too many bounces": (_set("render.bounces", 5), "render.bounces: expected an integer in "
                         "[0, 4], got 5"),
    "zero width": (_set("render.size", [0, 48]),
                   "render.size: expected 2 integers in [1, 16384], got [0, 48]"),
    "short vector": (_set("lights[0].center", [0, 1]),
                     "lights[0].center: expected 3 numbers, got [0, 1]"),
    "long vector": (_set("sun.irradiance", [1, 1, 1, 1]),
                    "sun.irradiance: expected 3 non-negative numbers, got [1, 1, 1, 1]"),
    "table for vector": (_set("camera.target", {"x": 0}),
                         "camera.target: expected 3 numbers, got a table"),
    "array for table": (_set("camera", [1, 2]), "camera: expected a table, got [1, 2]"),
    "table for array of tables": (_set("meshes", {"primitive": "plane"}),
                                  "meshes: expected an array of tables ([[meshes]] sections)"),
    "nan": (_set("materials.glow.emission", [NAN, 0, 0]), "materials.glow.emission: expected "
            "3 non-negative numbers, got [nan, 0, 0]"),
    "inf": (_set("camera.far", INF), "camera.far: expected a number > 0.1, got inf"),
    "too large for float32": (_set("lights[0].center", [1e39, 0, 0]), "lights[0].center"),
    "zero in float32": (_set("meshes[1].scale", 1e-300), "meshes[1].scale: expected a "
                        "positive number or 3 positive numbers, got 1e-300"),
    "nan transform": (_set("meshes[1].translate", [0, NAN, 0]), "meshes[1].translate: "
                      "expected 3 numbers, got [0, nan, 0]"),
    "nan keyframe time": (_set("camera.keyframes[1].time", NAN),
                          "camera.keyframes[1].time: expected a number, got nan"),
    "negative albedo": (_set("materials.white.albedo", [-0.1, 0.5, 0.5]),
                        "materials.white.albedo: expected 3 numbers in [0, 1], got [-0.1, 0.5, "
                        "0.5]"),
    "albedo above one": (_set("materials.white.albedo", [0.5, 1.2, 0.5]),
                         "materials.white.albedo: expected 3 numbers in [0, 1]"),
    "negative radiance": (_set("lights[1].radiance", [-1, 1, 1]),
                          "lights[1].radiance: expected 3 non-negative numbers, got [-1, 1, 1]"),
    "negative emission": (_set("materials.glow.emission", [0, -2, 0]),
                          "materials.glow.emission: expected 3 non-negative numbers"),
    "negative bump strength": (_set("materials.glow.normal_map.strength", -1),
                               "materials.glow.normal_map.strength: expected a non-negative "
                               "number, got -1"),
    "zero scale": (_set("meshes[1].scale", 0), "meshes[1].scale: expected a positive number "
                   "or 3 positive numbers, got 0"),
    "zero scale axis": (_set("meshes[1].scale", [1, 0, 1]), "meshes[1].scale: expected a "
                        "positive number or 3 positive numbers, got [1, 0, 1]"),
    "zero keyframe scale": (_set("meshes[2].keyframes[1].scale", 0.0),
                            "meshes[2].keyframes[1].scale: expected a positive number"),
    "file name with NUL": (_set("meshes[0]", {"file": "a\x00.obj", "material": "white"}),
                           "meshes[0].file: no such mesh file: "),
    "unknown material": (_set("meshes[0].material", "blue"), 'meshes[0].material: unknown '
                         'material "blue"; defined materials: white, glow'),
    "file and primitive": (_set("meshes[0].file", "x.obj"),
                           "meshes[0]: expected exactly one of the keys file and primitive"),
    "unknown primitive": (_set("meshes[0].primitive", "torus"), 'meshes[0].primitive: '
                          'expected "plane" or "box" or "sphere", got "torus"'),
    "zero sun direction": (_set("sun.direction", [0, 0, 0]), "sun.direction: expected a "
                           "non-zero direction, got [0, 0, 0]"),
    "sun too wide": (_set("sun.angular_radius", 20), "sun.angular_radius: expected a number "
                     "in (0, 10], got 20"),
    "unknown sky": (_set("sky.type", "hdri"), 'sky.type: expected "constant" or "gradient"'),
    "camera at its target": (_set("camera.target", [0, 1, 5]), "camera.target: expected a "
                             "point other than the position"),
    "keyframed camera at its target": (_set("camera.keyframes[1].target", [5, 1, 0]),
                                       "camera.keyframes[1].target: expected a point other "
                                       "than the position"),
    "up along the view": (_set("camera.up", [0, 0, 2]), "camera.up: expected a direction not "
                          "parallel to the view direction (target - position) of camera, "
                          "got [0, 0, 2]"),
    "up along a keyframe's view": (_set("camera.keyframes[1].position", [0, 5, 0]),
                                   "camera.up: expected a direction not parallel to the view "
                                   "direction (target - position) of camera.keyframes[1]"),
    "zero up": (_set("camera.up", [0, 0, 0]), "camera.up: expected a non-zero direction"),
    "fov 180": (_set("camera.fov", 180), "camera.fov: expected a number in (0, 180), got 180"),
    "far before near": (_set("camera.far", 0.05), "camera.far: expected a number > 0.1"),
    "one keyframe": (_set("camera.keyframes", [{"time": 0.0}]),
                     "camera.keyframes: expected at least 2 keyframes, got 1"),
    "keyframe times equal": (_set("camera.keyframes[1].time", 0.0), "camera.keyframes[1].time: "
                             "expected a time greater than the previous keyframe's 0"),
    "keyframe times decreasing": (_set("meshes[2].keyframes[1].time", -1.0),
                                  "meshes[2].keyframes[1].time: expected a time greater"),
    "zero-area quad light": (_set("lights[1].edge_v", [2, 0, 0]), "lights[1]: edge_u [1, 0, 0] "
                             "and edge_v [2, 0, 0] span zero area"),
    "zero quad edge": (_set("lights[1].edge_u", [0, 0, 0]), "lights[1]: edge_u"),
    "zero sphere radius": (_set("lights[0].radius", 0), "lights[0].radius: expected a positive "
                           "number, got 0"),
    "negative sphere radius": (_set("lights[0].radius", -0.5),
                               "lights[0].radius: expected a positive number, got -0.5"),
    "unknown light type": (_set("lights[0].type", "spot"),
                           'lights[0].type: expected "quad" or "sphere", got "spot"'),
    "missing light type": (_delete("sky.type"), "sky.type: missing required key"),
    "sphere subdivisions": (_set("meshes[2].subdivisions", 2), "meshes[2].subdivisions: "
                            "expected an integer in [3, 512], got 2"),
    "one light keyframe": (_set("lights[0].keyframes", [{"time": 0.0}]),
                           "lights[0].keyframes: expected at least 2 keyframes, got 1"),
    "quad keyframe with a sphere's key": (
        _set("lights[1].keyframes", [{"time": 0.0}, {"time": 1.0, "center": [0, 3, 0]}]),
        "lights[1].keyframes[1].center: unknown key"),
    "negative keyframe radiance": (
        _set("lights[0].keyframes", [{"time": 0.0}, {"time": 1.0, "radiance": [1, -1, 1]}]),
        "lights[0].keyframes[1].radiance: expected"),
    "light keyframe times decreasing": (
        _set("lights[0].keyframes", [{"time": 1.0}, {"time": 0.5}]),
        "lights[0].keyframes[1].time: expected a time greater"),
}


@pytest.mark.parametrize("change, expected", BAD_INPUT.values(), ids=BAD_INPUT.keys())
def test_bad_input(tmp_path: Path, change: Callable[[dict[str, Any]], None],
                   expected: str) -> None:
    document = base_document()
    change(document)
    path = write_scene(tmp_path, document)
    assert scene_error(path).startswith(f"{path}: {expected}")


def test_missing_scene_file(tmp_path: Path) -> None:
    assert scene_error(tmp_path / "nowhere.toml").endswith(": scene file not found")


def test_toml_syntax_error_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[camera]\nposition = [0, 1, 5]\nfov 40\n")
    message = scene_error(path)
    assert "invalid TOML" in message and "line 3" in message


def test_file_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(b'[camera]\nname = "\xff"\n')
    assert "invalid TOML" in scene_error(path)


def test_missing_mesh_file(tmp_path: Path) -> None:
    document = base_document()
    document["meshes"][0] = {"file": "missing.obj", "material": "white"}
    message = scene_error(write_scene(tmp_path, document))
    assert ": meshes[0].file: no such mesh file: " in message and "missing.obj" in message


def test_mesh_file_trimesh_cannot_load(tmp_path: Path) -> None:
    message = scene_error(write_mesh_scene(tmp_path, "broken.ply", b"garbage\x00\x01"))
    assert ": meshes[0].file: cannot load broken.ply: " in message


def test_mesh_file_with_bad_face_index(tmp_path: Path) -> None:
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n"
    message = scene_error(write_mesh_scene(tmp_path, "bad_index.obj", text))
    assert ": meshes[0].file: cannot load bad_index.obj: " in message


@pytest.mark.parametrize("text", ["# no geometry\n", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"],
                         ids=["empty", "points only"])
def test_mesh_without_faces(tmp_path: Path, text: str) -> None:
    message = scene_error(write_mesh_scene(tmp_path, "empty.obj", text))
    assert message.endswith(": meshes[0].file: empty.obj contains no triangles")


def test_fully_degenerate_mesh(tmp_path: Path) -> None:
    text = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 4 4 1\n"
    message = scene_error(write_mesh_scene(tmp_path, "flat.obj", text))
    assert message.endswith(": meshes[0].file: every face of flat.obj has zero area")


def test_zero_area_faces_are_dropped(tmp_path: Path) -> None:
    text = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n"
    scene = load_scene(write_mesh_scene(tmp_path, "partly_flat.obj", text))
    mesh = scene.meshes[0]
    assert len(mesh.indices) == 1 and len(mesh.positions) == 3  # unused vertex removed too
    np.testing.assert_allclose(mesh.normals, [[0, 0, 1]] * 3)


@pytest.mark.parametrize("vertex", ["v nan 0 0", "v 0 inf 0"])
def test_non_finite_vertex_data(tmp_path: Path, vertex: str) -> None:
    text = f"{vertex}\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    message = scene_error(write_mesh_scene(tmp_path, "nan.obj", text))
    assert message.endswith(": meshes[0].file: nan.obj has non-finite vertex data (NaN or Inf)")


def test_file_normals_are_kept_and_duplicates_merged(tmp_path: Path) -> None:
    # Two faces folded at 90 degrees that share an edge through duplicated vertices: merged,
    # they get smooth normals; with per-face file normals, they stay flat.
    corners = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 0\nv 1 0 0\nv 0 0 1\n"
    smooth = load_scene(write_mesh_scene(tmp_path, "fold.obj", corners + "f 1 2 3\nf 5 4 6\n"))
    assert len(smooth.meshes[0].positions) == 4
    flat_text = corners + "vn 0 0 1\nvn 0 1 0\nf 1//1 2//1 3//1\nf 5//2 4//2 6//2\n"
    flat = load_scene(write_mesh_scene(tmp_path, "fold_flat.obj", flat_text)).meshes[0]
    assert len(flat.positions) == 6
    np.testing.assert_allclose(np.abs(flat.normals).max(axis=1), 1.0)


def test_gltf_scene_is_flattened_with_node_transforms(tmp_path: Path) -> None:
    gltf = trimesh.Scene()
    box = trimesh.creation.box(extents=[1, 1, 1])
    gltf.add_geometry(box, transform=trimesh.transformations.translation_matrix([10, 0, 0]))
    gltf.add_geometry(box, transform=trimesh.transformations.translation_matrix([0, 0, -10]))
    (tmp_path / "two_boxes.glb").write_bytes(gltf.export(file_type="glb"))
    document = base_document()
    document["meshes"][0] = {"file": "two_boxes.glb", "material": "white"}
    meshes = [mesh for mesh in load_scene(write_scene(tmp_path, document)).meshes
              if mesh.name.startswith("two_boxes/")]  # one per placed box
    assert [len(mesh.indices) for mesh in meshes] == [12, 12]
    positions = np.concatenate([mesh.positions for mesh in meshes])
    np.testing.assert_allclose(positions.min(axis=0), [-0.5, -0.5, -10.5])
    np.testing.assert_allclose(positions.max(axis=0), [10.5, 0.5, 0.5])


def _textured_document(tmp_path: Path) -> dict[str, Any]:
    Image.new("RGB", (4, 4), (128, 128, 255)).save(tmp_path / "normal.png")
    Image.new("RGB", (4, 4), (200, 100, 50)).save(tmp_path / "albedo.png")
    document = base_document()
    document["materials"]["white"].update(
        albedo_texture="albedo.png", normal_map={"type": "texture", "texture": "normal.png"})
    return document


def test_textures_resolve_beside_the_scene(tmp_path: Path) -> None:
    material = load_scene(write_scene(tmp_path, _textured_document(tmp_path))).materials[0]
    assert material.albedo_texture == tmp_path / "albedo.png"
    assert material.normal_map is not None and material.normal_map.kind == "texture"
    assert material.normal_map.texture == tmp_path / "normal.png"
    assert material.normal_map.strength == 1.0


def test_missing_texture(tmp_path: Path) -> None:
    document = _textured_document(tmp_path)
    document["materials"]["white"]["albedo_texture"] = "nothing.png"
    message = scene_error(write_scene(tmp_path, document))
    assert ": materials.white.albedo_texture: no such image file: " in message


def test_texture_pillow_cannot_read(tmp_path: Path) -> None:
    document = _textured_document(tmp_path)
    (tmp_path / "normal.png").write_bytes(b"not a png")
    message = scene_error(write_scene(tmp_path, document))
    assert ": materials.white.normal_map.texture: cannot read image normal.png: " in message


# Any single change to a valid scene must load or raise SceneError: never a traceback.

def _leaf_paths(node: Any, prefix: str = "") -> list[str]:
    items = node.items() if isinstance(node, dict) else enumerate(node)
    paths = []
    for key, value in items:
        path = f"{prefix}[{key}]" if isinstance(key, int) else f"{prefix}.{key}".lstrip(".")
        paths.append(path)
        if isinstance(value, dict | list) and value:
            paths.extend(_leaf_paths(value, path))
    return paths


_TOML_VALUES = st.one_of(
    st.integers(-3, 3), st.floats(), st.booleans(), st.text("ab./\x00", max_size=4),
    st.lists(st.one_of(st.integers(-2, 2), st.floats(-2, 2), st.booleans()), max_size=4),
    st.just({}), st.just([{}]),
)


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(_leaf_paths(base_document())), value=_TOML_VALUES)
def test_any_single_change_loads_or_raises_scene_error(tmp_path: Path, path: str,
                                                       value: Any) -> None:
    document = copy.deepcopy(base_document())
    _set(path, value)(document)
    try:
        load_scene(write_scene(tmp_path, document))
    except SceneError as error:
        assert "\n" not in str(error)


# --- animation sampling


def _vec(*values: float) -> np.ndarray:
    return np.array(values, dtype=np.float32)


def test_static_transform_scales_then_rotates_then_translates() -> None:
    transform = Transform(_vec(1, 2, 3), _vec(0, 90, 0), _vec(2, 2, 2))
    matrix = transform.matrix_at(5.0)
    assert matrix.dtype == np.float64 and not transform.animated
    np.testing.assert_allclose(matrix @ [1, 0, 0, 1], [1, 2, 1, 1], atol=1e-12)  # +x -> -z


def test_euler_xyz_rotates_about_x_first() -> None:
    matrix = Transform(_vec(0, 0, 0), _vec(90, 90, 0), _vec(1, 1, 1)).matrix_at(0.0)
    # about x, +y goes to +z; then about y, +z goes to +x
    np.testing.assert_allclose(matrix @ [0, 1, 0, 0], [1, 0, 0, 0], atol=1e-12)


def test_transform_keyframes_interpolate_linearly_and_clamp() -> None:
    keyframes = (Keyframe(1.0, (_vec(0, 0, 0), _vec(0, 0, 0), _vec(1, 1, 1))),
                 Keyframe(3.0, (_vec(4, 0, 0), _vec(0, 0, 90), _vec(3, 3, 3))))
    transform = Transform(_vec(9, 9, 9), _vec(0, 0, 0), _vec(1, 1, 1), keyframes)
    assert transform.animated
    middle = transform.matrix_at(2.0)
    np.testing.assert_allclose(middle[:3, 3], [2, 0, 0])
    angle = math.radians(45)
    np.testing.assert_allclose(middle[:3, 0], [2 * math.cos(angle), 2 * math.sin(angle), 0])
    np.testing.assert_allclose(transform.matrix_at(-1.0), transform.matrix_at(1.0))
    np.testing.assert_allclose(transform.matrix_at(10.0)[:3, 3], [4, 0, 0])


def test_camera_interpolates_position_and_target_and_clamps() -> None:
    keyframes = (Keyframe(0.0, (_vec(0, 0, 5), _vec(0, 0, 0))),
                 Keyframe(1.0, (_vec(5, 0, 0), _vec(0, 1, 0))),
                 Keyframe(3.0, (_vec(5, 0, 4), _vec(0, 1, 0))))
    camera = Camera(_vec(0, 0, 5), _vec(0, 0, 0), _vec(0, 1, 0), 40.0, 0.1, 100.0, keyframes)
    position, target = camera.at(0.5)
    np.testing.assert_allclose(position, [2.5, 0, 2.5])
    np.testing.assert_allclose(target, [0, 0.5, 0])
    np.testing.assert_allclose(camera.at(2.0)[0], [5, 0, 2])
    np.testing.assert_allclose(camera.at(-4.0)[0], [0, 0, 5])
    np.testing.assert_allclose(camera.at(30.0)[0], [5, 0, 4])


def test_static_camera_ignores_time() -> None:
    camera = Camera(_vec(0, 0, 5), _vec(0, 0, 0), _vec(0, 1, 0), 40.0, 0.1, 100.0)
    assert not camera.animated
    np.testing.assert_allclose(camera.at(7.0)[0], [0, 0, 5])


def test_loaded_keyframes_inherit_static_parts(tmp_path: Path) -> None:
    scene = load_scene(write_scene(tmp_path, base_document()))
    first, second = scene.camera.keyframes
    np.testing.assert_allclose(first.values[1], [0, 1, 0])  # target from [camera]
    np.testing.assert_allclose(second.values[1], [0, 0.5, 0])
    sphere = scene.meshes[2].transform
    np.testing.assert_allclose(sphere.matrix_at(1.0)[:3, 3], [0.5, 2, 0])
    np.testing.assert_allclose(np.diag(sphere.matrix_at(1.0))[:3], [1.5, 1.5, 1.5])


def test_light_keyframes_move_linearly_and_step_radiance(tmp_path: Path) -> None:
    """A light's position (sphere centre, quad corner) interpolates like a mesh's; its
    radiance steps: the value of the last key at or before the time, so a light switches
    off at an instant. Keys inherit the light's static values; a light that changes makes
    the scene animated (motion vectors)."""
    document = base_document()
    document["camera"].pop("keyframes")
    document["meshes"][2].pop("keyframes")
    document["lights"][0]["keyframes"] = [{"time": 0.0},
                                          {"time": 2.0, "center": [3, 3, 1]}]
    document["lights"][1]["keyframes"] = [{"time": 0.0},
                                          {"time": 1.0, "radiance": [0, 0, 0]}]
    scene = load_scene(write_scene(tmp_path, document))
    sphere, quad = scene.sphere_lights[0], scene.quad_lights[0]
    assert scene.animated and scene.lights_animated and sphere.animated and quad.animated
    np.testing.assert_allclose(sphere.position_at(1.0), [2, 3, 1])
    np.testing.assert_allclose(sphere.offset_at(1.0), [1, 0, 0])
    np.testing.assert_allclose(sphere.radiance_at(1.5), [10, 10, 10])
    np.testing.assert_allclose(quad.position_at(0.5), [0, 3, 0])
    np.testing.assert_allclose(quad.radiance_at(0.999), [5, 5, 5])
    np.testing.assert_allclose(quad.radiance_at(1.0), [0, 0, 0])
    np.testing.assert_allclose(quad.radiance_at(9.0), [0, 0, 0])
    np.testing.assert_allclose(quad.radiance_at(-1.0), [5, 5, 5])


def test_dynamic_scene(shipped: dict[str, Scene]) -> None:
    scene = shipped["dynamic"]
    assert scene.animated and not scene.camera.animated and scene.lights_animated
    assert scene.meshes[2].transform.animated
    quad = scene.quad_lights[0]
    assert quad.radiance_at(0.79).any() and not quad.radiance_at(0.8).any()


def test_readme_example_loads(tmp_path: Path) -> None:
    readme = (SCENE_DIR.parent / "README.md").read_text(encoding="utf-8")
    (example,) = re.findall(r"```toml\n(.*?)```", readme, flags=re.DOTALL)
    for name in ["albedo.png", "normal.png"]:
        Image.new("RGB", (2, 2)).save(tmp_path / name)
    example = example.replace('"../meshes/example/', '"').replace(
        '"../meshes/', json.dumps(str(SCENE_DIR.parent / "meshes") + "/")[:-1])
    path = tmp_path / "example.toml"
    path.write_text(example, encoding="utf-8")
    scene = load_scene(path)
    assert [m.name for m in scene.meshes] == ["cbox_floor", "plane", "box", "sphere"]
    assert scene.meshes[1].transform.animated and scene.camera.animated
    assert len(scene.quad_lights) == len(scene.sphere_lights) == 1
    assert scene.sun is not None and scene.sky is not None and scene.sky.kind == "constant"
    assert scene.settings.exposure == 1.0
