"""Scenes: the TOML scene format (assets/README.md documents it) and its strict loader.

All quantities are in world units, right-handed, y up; vectors are float32 numpy arrays
unless said otherwise. Every problem with a scene file raises SceneError with one line,
'<file>: <key path>: <problem>'.
"""

from __future__ import annotations

import bisect
import io
import logging
import math
import os
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from PIL import Image

from app import primitives
from app.environment import EnvironmentImageError, read_environment_image
from app.mesh_cache import cached_geometry
from app.primitives import Geometry
from app.settings import RenderSettings, settings_from_table
from app.toml_read import (
    NON_NEGATIVE,
    POSITIVE,
    UNIT_INTERVAL,
    Bounds,
    SceneError,
    check_keys,
    fail,
    key_path,
    read_number,
    read_number_or_vector,
    read_str,
    read_table,
    read_tables,
    read_vector,
    show,
)

if TYPE_CHECKING:  # trimesh (with scipy, networkx) is 0.5 s of start-up: imported on use
    import trimesh

# trimesh logs optional-dependency fallbacks (with tracebacks) as warnings; problems that
# matter reach the user as SceneError instead.
logging.getLogger("trimesh").setLevel(logging.ERROR)

__all__ = [
    "Camera", "Environment", "Keyframe", "Material", "Mesh", "NormalMap", "QuadLight", "Scene",
    "SceneError", "Sky", "SphereLight", "Sun", "TextureImage", "Transform", "load_scene",
]

# Dataclasses holding arrays use eq=False: numpy arrays make field-wise == and hashing
# ambiguous, so these compare by identity.


@dataclass(frozen=True, eq=False)
class TextureImage:
    """A texture decoded in memory: a glTF file's image (app/gltf.py), which may live
    inside the file or be derived from two of its images."""

    name: str
    image: Image.Image  # RGBA, 8 bits per channel
    source: Path  # the file it was read from (the glTF file for embedded images)


@dataclass(frozen=True, eq=False)
class NormalMap:
    kind: str  # "bumps" (procedural) or "texture" (tangent-space RGB normal map)
    strength: float  # >= 0
    frequency: float  # bumps per world unit (bumps only, > 0; 0.0 for textures)
    texture: Path | TextureImage | None  # texture only: a Pillow-loadable image


@dataclass(frozen=True, eq=False)
class Material:
    name: str
    albedo: np.ndarray  # (3,) linear RGB in [0, 1]
    emission: np.ndarray  # (3,) linear radiance >= 0
    albedo_texture: Path | TextureImage | None  # sRGB image; multiplies albedo
    normal_map: NormalMap | None
    # glTF alphaMode MASK (app/gltf.py): where the albedo texture's alpha is below this,
    # the surface is a hole, to the camera and to rays; None: opaque.
    alpha_cutoff: float | None = None
    # sRGB image multiplying emission (glTF emissiveTexture): drawn by the G-buffer; rays
    # that hit the mesh see emission x its mean colour (app/gpu_scene.py).
    emission_texture: Path | TextureImage | None = None
    # False (glTF doubleSided false, its default): the camera does not see the back faces,
    # as a rasteriser culls them; rays still hit both sides (a closed mesh looks the same).
    double_sided: bool = True


@dataclass(frozen=True, eq=False)
class Keyframe:
    """One key of an animation: the animated vectors at `time` seconds.

    Mesh keyframes hold (translate, rotate_deg, scale), camera keyframes (position, target).
    """

    time: float
    values: tuple[np.ndarray, ...]


def _interpolate(keyframes: tuple[Keyframe, ...], time: float) -> tuple[np.ndarray, ...]:
    """The keyframe values at `time` (float64): linear between keys, clamped outside."""
    times = [key.time for key in keyframes]
    if time <= times[0]:
        return tuple(v.astype(np.float64) for v in keyframes[0].values)
    if time >= times[-1]:
        return tuple(v.astype(np.float64) for v in keyframes[-1].values)
    i = bisect.bisect_right(times, time) - 1
    before, after = keyframes[i], keyframes[i + 1]
    w = (time - before.time) / (after.time - before.time)
    return tuple((1.0 - w) * a.astype(np.float64) + w * b.astype(np.float64)
                 for a, b in zip(before.values, after.values, strict=True))


def _rotation_xyz(degrees: np.ndarray) -> np.ndarray:
    """3x3 rotation for Euler XYZ degrees: about x first, then y, then z (world axes)."""
    x, y, z = np.radians(np.asarray(degrees, dtype=np.float64))
    rx = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rz = np.array([[math.cos(z), -math.sin(z), 0], [math.sin(z), math.cos(z), 0], [0, 0, 1]])
    return rz @ ry @ rx


@dataclass(frozen=True, eq=False)
class Transform:
    """Object to world: scale, then rotate (Euler XYZ degrees), then translate."""

    translate: np.ndarray  # (3,)
    rotate_deg: np.ndarray  # (3,)
    scale: np.ndarray  # (3,), all > 0
    keyframes: tuple[Keyframe, ...] = ()  # values (translate, rotate_deg, scale); >= 2 or none

    @property
    def animated(self) -> bool:
        return bool(self.keyframes)

    def matrix_at(self, time: float) -> np.ndarray:
        """4x4 float64 object-to-world matrix for column vectors (p' = M @ p)."""
        if self.keyframes:
            translate, rotate_deg, scale = _interpolate(self.keyframes, time)
        else:
            translate, rotate_deg, scale = self.translate, self.rotate_deg, self.scale
        matrix = np.eye(4)
        matrix[:3, :3] = _rotation_xyz(rotate_deg) * np.asarray(scale, dtype=np.float64)
        matrix[:3, 3] = translate
        return matrix


@dataclass(frozen=True, eq=False)
class Mesh:
    name: str
    positions: np.ndarray  # (V, 3) float32, object space
    normals: np.ndarray  # (V, 3) float32, unit smooth vertex normals, object space
    uvs: np.ndarray | None  # (V, 2) float32
    indices: np.ndarray  # (F, 3) uint32, no zero-area faces
    material: int  # index into Scene.materials
    transform: Transform


def _step(keyframes: tuple[Keyframe, ...], time: float, part: int) -> np.ndarray:
    """Value `part` of the last keyframe at or before `time` (the first one's before it):
    a step, so that a light switches on or off at an instant rather than fading."""
    times = [key.time for key in keyframes]
    i = max(bisect.bisect_right(times, time) - 1, 0)
    return keyframes[i].values[part].astype(np.float64)


class _AnimatedLight:
    """Light keyframes hold (position, radiance): the position (a quad's corner, a sphere's
    centre) moves linearly between keys, the radiance steps (app/scene.py _step)."""

    keyframes: tuple[Keyframe, ...]
    radiance: np.ndarray

    @property
    def animated(self) -> bool:
        return bool(self.keyframes)

    def _position(self) -> np.ndarray:
        raise NotImplementedError

    def position_at(self, time: float) -> np.ndarray:
        if not self.keyframes:
            return self._position().astype(np.float64)
        return _interpolate(self.keyframes, time)[0]

    def offset_at(self, time: float) -> np.ndarray:
        """How far the light moved from its static position (its geometry's translation)."""
        return self.position_at(time) - self._position().astype(np.float64)

    def radiance_at(self, time: float) -> np.ndarray:
        if not self.keyframes:
            return self.radiance.astype(np.float64)
        return _step(self.keyframes, time, 1)


@dataclass(frozen=True, eq=False)
class QuadLight(_AnimatedLight):
    """A one-sided parallelogram emitting on the side of normalize(cross(edge_u, edge_v))."""

    corner: np.ndarray
    edge_u: np.ndarray
    edge_v: np.ndarray
    radiance: np.ndarray
    keyframes: tuple[Keyframe, ...] = ()  # values (corner, radiance); >= 2 or none

    def _position(self) -> np.ndarray:
        return self.corner


@dataclass(frozen=True, eq=False)
class SphereLight(_AnimatedLight):
    center: np.ndarray
    radius: float
    radiance: np.ndarray
    keyframes: tuple[Keyframe, ...] = ()  # values (center, radiance); >= 2 or none

    def _position(self) -> np.ndarray:
        return self.center


@dataclass(frozen=True, eq=False)
class Sun:
    direction: np.ndarray  # unit vector pointing toward the sun
    irradiance: np.ndarray  # W/m^2 on a plane facing the sun
    angular_radius_deg: float  # (0, 10]


@dataclass(frozen=True, eq=False)
class Environment:
    """An equirectangular HDR image around the scene (app/environment.py: its mapping)."""

    image: Path
    radiance: np.ndarray  # (H, W, 3) float32, the image times intensity, top row first
    intensity: float  # >= 0
    rotation_deg: float  # about +y, counter-clockwise seen from above


@dataclass(frozen=True, eq=False)
class Sky:
    kind: str  # "constant" (zenith == horizon == ground), "gradient" or "environment"
    zenith: np.ndarray  # the gradient's colours (zero for an environment)
    horizon: np.ndarray
    ground: np.ndarray
    environment: Environment | None = None  # kind "environment" only


@dataclass(frozen=True, eq=False)
class Camera:
    position: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov_y_deg: float  # vertical field of view, (0, 180)
    near: float
    far: float
    keyframes: tuple[Keyframe, ...] = ()  # values (position, target); >= 2 or none

    @property
    def animated(self) -> bool:
        return bool(self.keyframes)

    def at(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        """(position, target) at `time` seconds, float64."""
        if self.keyframes:
            position, target = _interpolate(self.keyframes, time)
            return position, target
        return self.position.astype(np.float64), self.target.astype(np.float64)


@dataclass(frozen=True, eq=False)
class Scene:
    path: Path
    camera: Camera
    materials: tuple[Material, ...]
    meshes: tuple[Mesh, ...]
    quad_lights: tuple[QuadLight, ...]
    sphere_lights: tuple[SphereLight, ...]
    sun: Sun | None
    sky: Sky | None
    settings: RenderSettings

    def _mesh_materials(self) -> list[Material]:
        return [self.materials[mesh.material] for mesh in self.meshes]

    @property
    def has_area_lights(self) -> bool:
        return bool(self.quad_lights or self.sphere_lights)

    @property
    def has_emissive_meshes(self) -> bool:
        return any(bool(m.emission.any()) for m in self._mesh_materials())

    @property
    def has_albedo_textures(self) -> bool:
        return any(m.albedo_texture is not None for m in self._mesh_materials())

    @property
    def has_alpha_masks(self) -> bool:
        return any(m.alpha_cutoff is not None for m in self._mesh_materials())

    @property
    def has_normal_maps(self) -> bool:
        return any(m.normal_map is not None for m in self._mesh_materials())

    @property
    def animated(self) -> bool:
        return (self.camera.animated or any(mesh.transform.animated for mesh in self.meshes)
                or self.lights_animated)

    @property
    def lights_animated(self) -> bool:
        """A light moves or changes radiance (its keyframes)."""
        return any(light.animated for light in (*self.quad_lights, *self.sphere_lights))

    @property
    def triangle_count(self) -> int:
        return sum(len(mesh.indices) for mesh in self.meshes)


# ---------------------------------------------------------------------------------------
# Loading


def load_scene(path: str | Path) -> Scene:
    """A TOML scene, or a glTF file (.gltf, .glb) on its own (app/gltf.py gltf_scene)."""
    from app import gltf  # it imports this module

    path = Path(path)
    try:
        if path.suffix.lower() in gltf.GLTF_SUFFIXES:
            if not path.exists():
                raise SceneError("scene file not found")
            return gltf.gltf_scene(path.resolve(), settings_from_table({}, "render"))
        document = _read_toml(path)
        return _scene_from_document(document, path.resolve())
    except SceneError as error:
        raise SceneError(f"{path}: {error}") from None


def _read_toml(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise SceneError("scene file not found")
    try:
        with path.open("rb") as file:
            return tomllib.load(file)
    except tomllib.TOMLDecodeError as error:
        raise SceneError(f"invalid TOML: {error}") from None
    except UnicodeDecodeError:
        raise SceneError("invalid TOML: the file is not UTF-8 text") from None
    except OSError as error:
        raise SceneError(f"cannot read the file: {error.strerror}") from None


_TOP_LEVEL_KEYS = ["render", "camera", "materials", "meshes", "lights", "sun", "sky"]


def _scene_from_document(document: dict[str, Any], path: Path) -> Scene:
    check_keys(document, "", _TOP_LEVEL_KEYS)
    base = path.parent
    # Everything cheap first, so that a typo is reported before meshes take time to load.
    settings = settings_from_table(read_table(document, "render", "") or {}, "render")
    camera = _read_camera(read_table(document, "camera", "", required=True), "camera")
    lights = [_read_light(table, key_path("lights", i))
              for i, table in enumerate(read_tables(document, "lights", ""))]
    sun = read_table(document, "sun", "")
    sky = read_table(document, "sky", "")
    materials = list(_read_materials(read_table(document, "materials", "") or {}, base))
    material_index = {material.name: i for i, material in enumerate(materials)}
    meshes: list[Mesh] = []
    for i, table in enumerate(read_tables(document, "meshes", "", required=True)):
        meshes.extend(_read_mesh(table, key_path("meshes", i), base, material_index,
                                 materials))
    return Scene(
        path=path,
        camera=camera,
        materials=tuple(materials),
        meshes=tuple(meshes),
        quad_lights=tuple(light for light in lights if isinstance(light, QuadLight)),
        sphere_lights=tuple(light for light in lights if isinstance(light, SphereLight)),
        sun=None if sun is None else _read_sun(sun, "sun"),
        sky=None if sky is None else _read_sky(sky, "sky", base),
        settings=settings,
    )


def _nonzero_direction(vector: np.ndarray, where: str) -> np.ndarray:
    """`vector` normalised (float64); fails for a zero-length one."""
    length = float(np.linalg.norm(vector.astype(np.float64)))
    if length == 0.0:
        fail(where, f"expected a non-zero direction, got {show(vector)}")
    return vector.astype(np.float64) / length


def _read_keyframes(table: dict[str, Any], where: str,
                    parts: dict[str, Callable[..., np.ndarray]]) -> tuple[Keyframe, ...]:
    """The optional [[...keyframes]] array; `parts` reads each animated vector, called as
    read(keyframe_table, where=...), with the static value as its default."""
    tables = read_tables(table, "keyframes", where)
    if len(tables) == 1:
        fail(key_path(where, "keyframes"), "expected at least 2 keyframes, got 1")
    keyframes: list[Keyframe] = []
    for i, key_table in enumerate(tables):
        key_where = key_path(key_path(where, "keyframes"), i)
        check_keys(key_table, key_where, ["time", *parts])
        time = float(read_number(key_table, "time", key_where))
        if keyframes and time <= keyframes[-1].time:
            fail(key_path(key_where, "time"), f"expected a time greater than the previous "
                 f"keyframe's {keyframes[-1].time:g} (times must increase), got {time:g}")
        values = tuple(read(key_table, where=key_where) for read in parts.values())
        keyframes.append(Keyframe(time, values))
    return tuple(keyframes)


# --- camera


def _check_view(position: np.ndarray, target: np.ndarray, up: np.ndarray, where: str) -> None:
    """A camera needs a view direction, and an up vector that is not along it.

    `where` is the table holding position and target: the camera or one of its keyframes.
    """
    if np.array_equal(position, target):
        fail(key_path(where, "target"), f"expected a point other than the position, "
             f"got {show(target)} for both")
    view = (target - position).astype(np.float64)
    up_dir = _nonzero_direction(up, "camera.up")
    if np.linalg.norm(np.cross(view / np.linalg.norm(view), up_dir)) < 1e-6:
        fail("camera.up", f"expected a direction not parallel to the view direction "
             f"(target - position) of {where}, got {show(up)}")


def _closest_to_zero(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(w, |a + w (b - a)|) at the w in [0, 1] where the segment from a to b comes closest
    to zero: the closest approach of a linearly interpolated vector, solved exactly."""
    step = b - a
    squared = float(step @ step)
    w = 0.0 if squared == 0.0 else min(1.0, max(0.0, -float(a @ step) / squared))
    return w, float(np.linalg.norm(a + w * step))


def _check_path(keyframes: tuple[Keyframe, ...], up: np.ndarray, where: str) -> None:
    """Between keyframes the camera moves linearly, so the view direction (target -
    position) is linear too: it must not pass through zero (the camera through its
    target) nor along `up` (no image plane) anywhere between two keys, not only at them."""
    up_dir = up.astype(np.float64) / np.linalg.norm(up)
    for i in range(len(keyframes) - 1):
        before, after = keyframes[i], keyframes[i + 1]
        view_a = (before.values[1] - before.values[0]).astype(np.float64)
        view_b = (after.values[1] - after.values[0]).astype(np.float64)
        scale = max(np.linalg.norm(view_a), np.linalg.norm(view_b))
        keys = f"{key_path(where, 'keyframes')}[{i}] and [{i + 1}]"
        w, distance = _closest_to_zero(view_a, view_b)
        time = before.time + w * (after.time - before.time)
        if distance <= 1e-6 * scale:
            fail(keys, f"expected the camera's path to keep off its target, but the "
                 f"position reaches the target at time {time:g} s")
        w, across = _closest_to_zero(np.cross(view_a, up_dir), np.cross(view_b, up_dir))
        time = before.time + w * (after.time - before.time)
        view = view_a + w * (view_b - view_a)
        if across <= 1e-6 * max(float(np.linalg.norm(view)), 1e-30):
            fail(keys, f"expected the view direction to stay off camera.up {show(up)}, "
                 f"but it is parallel to it at time {time:g} s")


def _read_camera(table: dict[str, Any], where: str) -> Camera:
    check_keys(table, where, ["position", "target", "up", "fov", "near", "far", "keyframes"])
    position = read_vector(table, "position", where)
    target = read_vector(table, "target", where)
    up = read_vector(table, "up", where, default=np.array([0, 1, 0], dtype=np.float32))
    fov = read_number(table, "fov", where, Bounds(0, 180, low_open=True, high_open=True))
    near = read_number(table, "near", where, POSITIVE, default=0.01)
    far = read_number(table, "far", where, Bounds(near, low_open=True), default=1000.0)
    keyframes = _read_keyframes(table, where, {
        "position": partial(read_vector, key="position", default=position),
        "target": partial(read_vector, key="target", default=target),
    })
    _check_view(position, target, up, where)
    for i, key in enumerate(keyframes):
        _check_view(*key.values, up, key_path(key_path(where, "keyframes"), i))
    _check_path(keyframes, up, where)
    return Camera(position, target, up, float(fov), float(near), float(far), keyframes)


# --- materials


def _read_file_path(table: dict[str, Any], key: str, where: str, base: Path,
                    what: str) -> Path:
    """An existing file, named relative to the scene file's folder `base`."""
    # normpath rather than resolve(): resolve raises for names holding a NUL character
    path = Path(os.path.normpath(base / read_str(table, key, where)))
    if not path.is_file():
        fail(key_path(where, key), f"no such {what} file: {path}")
    return path


def _read_image_path(table: dict[str, Any], key: str, where: str, base: Path) -> Path:
    """An image file named relative to the scene file, checked to be one Pillow can read."""
    path = _read_file_path(table, key, where, base, "image")
    try:
        with Image.open(path) as image:
            image.verify()
    except Exception as error:  # Pillow raises many kinds for broken files
        fail(key_path(where, key), f"cannot read image {path.name}: {_one_line(error)}")
    return path


def _read_normal_map(table: dict[str, Any], where: str, base: Path) -> NormalMap:
    kind = read_str(table, "type", where, choices=["bumps", "texture"])
    strength = float(read_number(table, "strength", where, NON_NEGATIVE, default=1.0))
    if kind == "bumps":
        check_keys(table, where, ["type", "frequency", "strength"])
        frequency = float(read_number(table, "frequency", where, POSITIVE))
        return NormalMap(kind, strength, frequency, None)
    check_keys(table, where, ["type", "texture", "strength"])
    return NormalMap(kind, strength, 0.0, _read_image_path(table, "texture", where, base))


def _read_material(name: str, table: dict[str, Any], where: str, base: Path) -> Material:
    check_keys(table, where, ["albedo", "emission", "albedo_texture", "normal_map"])
    normal_map = read_table(table, "normal_map", where)
    return Material(
        name=name,
        albedo=read_vector(table, "albedo", where, bounds=UNIT_INTERVAL),
        emission=read_vector(table, "emission", where, bounds=NON_NEGATIVE,
                             default=np.zeros(3, dtype=np.float32)),
        albedo_texture=(_read_image_path(table, "albedo_texture", where, base)
                        if "albedo_texture" in table else None),
        normal_map=(None if normal_map is None
                    else _read_normal_map(normal_map, key_path(where, "normal_map"), base)),
    )


def _read_materials(table: dict[str, Any], base: Path) -> tuple[Material, ...]:
    materials = []
    for name in table:
        material_table = read_table(table, name, "materials")
        assert material_table is not None  # present: `name` comes from the table itself
        materials.append(_read_material(name, material_table, key_path("materials", name), base))
    return tuple(materials)


# --- meshes

_TRANSFORM_KEYS = ["translate", "rotate", "scale"]
_PRIMITIVE_KEYS = {"plane": ["size"], "box": ["size"], "sphere": ["radius", "subdivisions"]}


def _read_transform(table: dict[str, Any], where: str) -> Transform:
    translate = read_vector(table, "translate", where, default=np.zeros(3, dtype=np.float32))
    rotate = read_vector(table, "rotate", where, default=np.zeros(3, dtype=np.float32))
    # Positive scales only: a zero scale makes the matrix singular, and a negative one
    # would mirror the mesh and flip its winding.
    scale = read_number_or_vector(table, "scale", where, POSITIVE,
                                  default=np.ones(3, dtype=np.float32))
    keyframes = _read_keyframes(table, where, {
        "translate": partial(read_vector, key="translate", default=translate),
        "rotate": partial(read_vector, key="rotate", default=rotate),
        "scale": partial(read_number_or_vector, key="scale", bounds=POSITIVE, default=scale),
    })
    return Transform(translate, rotate, scale, keyframes)


def _read_primitive(table: dict[str, Any], where: str, kind: str) -> Geometry:
    if kind == "plane":
        return primitives.plane(*read_vector(table, "size", where, 2, POSITIVE))
    if kind == "box":
        return primitives.box(read_vector(table, "size", where, 3, POSITIVE))
    radius = read_number(table, "radius", where, POSITIVE)
    rings = read_number(table, "subdivisions", where, Bounds(3, 512), default=32, integer=True)
    return primitives.sphere(radius, rings)


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _trimesh_load(trimesh, path: Path):
    """trimesh.load, with an OBJ passed as text: trimesh guesses a text file's encoding
    with charset_normalizer (not installed), so one Latin-1 byte in a comment would fail;
    UTF-8 is read as such, anything else as Latin-1 (every byte is a character)."""
    if path.suffix.lower() != ".obj":
        return trimesh.load(path, process=False)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    if "\0" in text:
        raise ValueError("not a Wavefront OBJ text file (it holds NUL bytes)")
    resolver = trimesh.resolvers.FilePathResolver(str(path))
    return trimesh.load(io.StringIO(text), file_type="obj", resolver=resolver, process=False)


def _load_trimesh(path: Path, where: str) -> trimesh.Trimesh:
    """The file as one Trimesh: a trimesh.Scene is flattened with its node transforms."""
    import trimesh

    try:
        # process=False: trimesh would otherwise drop NaN vertices silently, and this
        # loader must report them.
        loaded = _trimesh_load(trimesh, path)
        if isinstance(loaded, trimesh.Scene):
            loaded = loaded.to_mesh()
    except Exception as error:  # trimesh raises many kinds for malformed files
        fail(where, f"cannot load {path.name}: {_one_line(error)}")
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        fail(where, f"{path.name} contains no triangles")
    return loaded


def _file_uvs(mesh: trimesh.Trimesh) -> np.ndarray | None:
    uv = getattr(mesh.visual, "uv", None)
    if uv is None or len(uv) != len(mesh.vertices):
        return None
    return np.asarray(uv, dtype=np.float32)


def _face_normals_and_areas(positions: np.ndarray,
                            indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    corners = positions.astype(np.float64)[indices]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    doubled_area = np.linalg.norm(cross, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return cross / doubled_area[:, None], doubled_area / 2.0


def _unit_normals(normals: np.ndarray, positions: np.ndarray,
                  indices: np.ndarray) -> np.ndarray:
    """`normals` normalised; where one is zero (its faces' normals cancel, or the file
    gave a zero vector), the normal of one of its faces instead."""
    face_normals, _ = _face_normals_and_areas(positions, indices)
    fallback = np.zeros_like(normals, dtype=np.float64)
    for corner in range(3):
        fallback[indices[:, corner]] = face_normals
    length = np.linalg.norm(normals, axis=1)
    usable = length > 1e-12
    fallback[usable] = normals[usable] / length[usable, None]
    return fallback.astype(np.float32)


def nonzero_area_faces(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """The faces whose area is not "zero" relative to the mesh size: float32 rounding makes
    collinear corners span a tiny area rather than exactly none."""
    if len(indices) == 0:
        return indices
    _, areas = _face_normals_and_areas(positions, indices)
    extent = float(np.ptp(positions, axis=0).max())
    return indices[areas > 1e-12 * extent * extent]


def _geometry_from_file(path: Path, where: str) -> Geometry:
    """Vertices, smooth normals, UVs and faces; zero-area faces are dropped.

    Coincident vertices are merged first (trimesh keeps apart those whose UVs or file
    normals differ), so that normals computed from faces are smooth across duplicates.
    """
    mesh = _load_trimesh(path, where)
    uvs = _file_uvs(mesh)
    if not (np.isfinite(np.asarray(mesh.vertices, dtype=np.float32)).all()
            and (uvs is None or np.isfinite(uvs).all())):
        fail(where, f"{path.name} has non-finite vertex data (NaN or Inf)")
    mesh.merge_vertices()  # changes the vertex count, so UVs are read again below
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
    if not np.isfinite(normals).all():
        fail(where, f"{path.name} has non-finite vertex normals (NaN or Inf)")

    positions = np.asarray(mesh.vertices, dtype=np.float32)
    indices = np.asarray(mesh.faces, dtype=np.int64)
    indices = nonzero_area_faces(positions, indices)
    if len(indices) == 0:
        fail(where, f"every face of {path.name} has zero area")

    used, compact = np.unique(indices, return_inverse=True)
    indices = compact.reshape(-1, 3)
    positions = positions[used]
    uvs = _file_uvs(mesh)
    return Geometry(
        positions=positions,
        normals=_unit_normals(normals[used], positions, indices),
        uvs=None if uvs is None else uvs[used],
        indices=indices.astype(np.uint32),
    )


def _read_mesh(table: dict[str, Any], where: str, base: Path, material_index: dict[str, int],
               materials: list[Material]) -> tuple[Mesh, ...]:
    """The table's mesh; a glTF file's meshes, each placed by its node transforms and then
    by the table's transform, with the file's materials (appended to `materials`) unless
    the table names one."""
    from app import gltf  # it imports this module

    if ("file" in table) == ("primitive" in table):
        fail(where, "expected exactly one of the keys file and primitive")
    common = ["material", *_TRANSFORM_KEYS, "keyframes"]
    if "file" in table:
        check_keys(table, where, ["file", *common])
        kind = None
    else:
        kind = read_str(table, "primitive", where, choices=list(_PRIMITIVE_KEYS))
        check_keys(table, where, ["primitive", *common, *_PRIMITIVE_KEYS[kind]])
    is_gltf = kind is None and read_str(table, "file", where).lower().endswith(
        gltf.GLTF_SUFFIXES)
    material = None
    if "material" in table or not is_gltf:  # a glTF file brings its own materials
        material = read_str(table, "material", where)
        if material not in material_index:
            defined = ", ".join(material_index) or "none"
            fail(key_path(where, "material"),
                 f'unknown material "{material}"; defined materials: {defined}')
    transform = _read_transform(table, where)
    # The geometry last: a mesh file is the slow part, so every other mistake comes first.
    if is_gltf:
        path = _read_file_path(table, "file", where, base, "mesh")
        return gltf.toml_meshes(path, key_path(where, "file"), transform,
                                None if material is None else material_index[material],
                                materials)
    if kind is None:
        path = _read_file_path(table, "file", where, base, "mesh")
        # app/mesh_cache.py: a file loaded before needs no trimesh import this time
        name, geometry = path.stem, cached_geometry(
            path, partial(_geometry_from_file, path, key_path(where, "file")))
    else:
        name, geometry = kind, _read_primitive(table, where, kind)
    assert material is not None  # required above for everything but glTF files
    return (Mesh(name=name, **geometry._asdict(), material=material_index[material],
                 transform=transform),)


# --- lights, sun and sky


def _read_quad_light(table: dict[str, Any], where: str) -> QuadLight:
    check_keys(table, where, ["type", "corner", "edge_u", "edge_v", "radiance", "keyframes"])
    edge_u = read_vector(table, "edge_u", where)
    edge_v = read_vector(table, "edge_v", where)
    normal = np.cross(edge_u.astype(np.float64), edge_v.astype(np.float64))
    if np.linalg.norm(normal) <= 1e-12 * np.linalg.norm(edge_u) * np.linalg.norm(edge_v):
        fail(where, f"edge_u {show(edge_u)} and edge_v {show(edge_v)} "
             f"span zero area; expected two non-parallel, non-zero edges")
    corner = read_vector(table, "corner", where)
    radiance = read_vector(table, "radiance", where, bounds=NON_NEGATIVE)
    return QuadLight(corner, edge_u, edge_v, radiance,
                     _read_light_keyframes(table, where, "corner", corner, radiance))


def _read_sphere_light(table: dict[str, Any], where: str) -> SphereLight:
    check_keys(table, where, ["type", "center", "radius", "radiance", "keyframes"])
    center = read_vector(table, "center", where)
    radiance = read_vector(table, "radiance", where, bounds=NON_NEGATIVE)
    return SphereLight(center, float(read_number(table, "radius", where, POSITIVE)), radiance,
                       _read_light_keyframes(table, where, "center", center, radiance))


def _read_light_keyframes(table: dict[str, Any], where: str, position_key: str,
                          position: np.ndarray, radiance: np.ndarray) -> tuple[Keyframe, ...]:
    """A light's [[lights.keyframes]]: its position key (corner or center) and radiance,
    each defaulting to the light's static value."""
    return _read_keyframes(table, where, {
        position_key: partial(read_vector, key=position_key, default=position),
        "radiance": partial(read_vector, key="radiance", bounds=NON_NEGATIVE,
                            default=radiance),
    })


_LIGHT_READERS = {"quad": _read_quad_light, "sphere": _read_sphere_light}


def _read_light(table: dict[str, Any], where: str) -> QuadLight | SphereLight:
    kind = read_str(table, "type", where, choices=list(_LIGHT_READERS))
    return _LIGHT_READERS[kind](table, where)


def _read_sun(table: dict[str, Any], where: str) -> Sun:
    check_keys(table, where, ["direction", "irradiance", "angular_radius"])
    direction = read_vector(table, "direction", where)
    return Sun(
        direction=_nonzero_direction(direction, key_path(where, "direction")).astype(np.float32),
        irradiance=read_vector(table, "irradiance", where, bounds=NON_NEGATIVE),
        angular_radius_deg=float(read_number(table, "angular_radius", where,
                                             Bounds(0, 10, low_open=True), default=0.27)),
    )


def _read_environment(table: dict[str, Any], where: str, base: Path) -> Environment:
    check_keys(table, where, ["type", "image", "intensity", "rotation"])
    intensity = float(read_number(table, "intensity", where, NON_NEGATIVE, default=1.0))
    rotation = float(read_number(table, "rotation", where, default=0.0))
    path = _read_file_path(table, "image", where, base, "image")
    try:
        pixels = read_environment_image(path)
    except EnvironmentImageError as error:
        fail(key_path(where, "image"), str(error))
    return Environment(path, (pixels * np.float32(intensity)).astype(np.float32), intensity,
                       rotation)


def _read_sky(table: dict[str, Any], where: str, base: Path) -> Sky:
    kind = read_str(table, "type", where, choices=["constant", "gradient", "environment"])
    if kind == "environment":
        zero = np.zeros(3, np.float32)
        return Sky(kind, zero, zero.copy(), zero.copy(), _read_environment(table, where, base))
    if kind == "constant":
        check_keys(table, where, ["type", "radiance"])
        radiance = read_vector(table, "radiance", where, bounds=NON_NEGATIVE)
        return Sky(kind, radiance, radiance.copy(), radiance.copy())
    check_keys(table, where, ["type", "zenith", "horizon", "ground"])
    zenith, horizon, ground = (read_vector(table, key, where, bounds=NON_NEGATIVE)
                               for key in ["zenith", "horizon", "ground"])
    return Sky(kind, zenith, horizon, ground)
