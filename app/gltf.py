"""glTF 2.0 files (.gltf with its buffers and images, and .glb): meshes with their own
materials, the node hierarchy, the first perspective camera and KHR_lights_punctual lights.

trimesh's glTF loader (already a dependency, so no second parser to install) decodes the
geometry: the GLB container's buffers, accessors with strides and sparse data, the scene
graph's world transforms. It is quiet where a renderer must not be (it skips a missing image,
a line primitive or an unknown required extension with a debug log) and it drops what tlight
reads (texCoord sets, KHR_texture_transform, normalTexture.scale, cameras below the root,
lights), so this module checks the JSON header first and reads materials, images, cameras
and lights from it itself. Every problem is one SceneError line naming the glTF key.

What a diffuse-only renderer does with the metallic-roughness model (assets/README.md
"glTF scenes"): albedo = baseColor x (1 - metallic) (a metal reflects no diffuse light);
alphaMode MASK cuts holes where the base colour's alpha is below alphaCutoff (BLEND is
drawn opaque); doubleSided false (the default) culls the back faces in the G-buffer, as
a rasteriser does, while rays hit both sides; roughness and occlusion are ignored;
emission = emissiveFactor (x KHR_materials_emissive_strength) x the emissiveTexture,
which the camera sees and whose mean colour rays see (emissive meshes emit one radiance
per material: lighting.comp's hits read the material row); spot lights are refused.
"""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn
from urllib.parse import unquote

import numpy as np
from PIL import Image

from app.scene import (
    Camera,
    Material,
    Mesh,
    NormalMap,
    Scene,
    SceneError,
    Sky,
    SphereLight,
    Sun,
    TextureImage,
    Transform,
    _unit_normals,
    nonzero_area_faces,
)
from app.settings import RenderSettings
from app.shared import linear_to_srgb, srgb_to_linear
from app.toml_read import fail

if TYPE_CHECKING:  # imported on use: trimesh is 0.5 s of start-up (app/scene.py)
    import trimesh

GLTF_SUFFIXES = (".gltf", ".glb")

# Extensions a file may list in extensionsRequired: the ones read here.
SUPPORTED_EXTENSIONS = ("KHR_lights_punctual", "KHR_materials_emissive_strength",
                        "KHR_texture_transform")

_TRIANGLES = 4
_MODE_NAMES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP", 5: "TRIANGLE_STRIP",
               6: "TRIANGLE_FAN"}
_GLB_MAGIC, _GLB_JSON, _GLB_BIN = 0x46546C67, 0x4E4F534A, 0x004E4942

# A primitive without a material: grey rather than the specification's default material,
# which is fully metallic and so would be black here.
_DEFAULT_ALBEDO = (0.8, 0.8, 0.8)
# A point light is a sphere of this fraction of the scene's bounding diagonal.
_POINT_LIGHT_RADIUS = 0.01


@dataclass(frozen=True, eq=False)
class GltfContent:
    """A file's meshes (world space: the node transforms applied, identity Transform),
    their materials (Mesh.material indexes these), the first perspective camera and the
    lights."""

    materials: tuple[Material, ...]
    meshes: tuple[Mesh, ...]
    camera: Camera | None
    sun: Sun | None
    sphere_lights: tuple[SphereLight, ...]


def _fail(where: str, problem: str) -> NoReturn:
    raise SceneError(f"{where}: {problem}" if where else problem)


# --- the file: header, buffers, images ------------------------------------------------


def _read_glb(data: bytes) -> tuple[dict[str, Any], bytes | None]:
    """The JSON chunk and the BIN chunk (None if absent) of a GLB file."""
    if len(data) < 20:
        _fail("", "not a GLB file (shorter than its 20-byte header)")
    magic, version, _length = struct.unpack_from("<III", data)
    if magic != _GLB_MAGIC:
        _fail("", "not a GLB file (no glTF magic number)")
    if version != 2:
        _fail("", f"GLB version {version}: only glTF 2.0 is supported")
    offset, header, binary = 12, None, None
    while offset + 8 <= len(data):
        size, kind = struct.unpack_from("<II", data, offset)
        chunk = data[offset + 8:offset + 8 + size]
        if len(chunk) != size:
            _fail("", f"GLB chunk at byte {offset} is cut short ({len(chunk)} of {size} bytes)")
        if kind == _GLB_JSON and header is None:
            header = _parse_json(chunk)
        elif kind == _GLB_BIN and binary is None:
            binary = chunk
        offset += 8 + size + (-size % 4)
    if header is None:
        _fail("", "GLB file has no JSON chunk")
    return header, binary


def _parse_json(data: bytes) -> dict[str, Any]:
    try:
        header = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        _fail("", f"invalid glTF JSON: {error}")
    if not isinstance(header, dict):
        _fail("", "invalid glTF JSON: expected an object at the top level")
    return header


def read_header(path: Path) -> tuple[dict[str, Any], bytes | None]:
    try:
        data = path.read_bytes()
    except OSError as error:
        _fail("", f"cannot read the file: {error.strerror}")
    if path.suffix.lower() == ".glb":
        return _read_glb(data)
    return _parse_json(data), None


def uri_bytes(uri: str, base: Path, where: str) -> bytes:
    """A data URI's bytes, or those of the file it names relative to the glTF file."""
    if uri.startswith("data:"):
        head, _, payload = uri.partition(",")
        if not head.endswith(";base64"):
            _fail(where, "only base64 data URIs are supported")
        try:
            return base64.b64decode(payload, validate=True)
        except ValueError:
            _fail(where, "invalid base64 in the data URI")
    path = base / unquote(uri)
    if not path.is_file():
        _fail(where, f"missing file {unquote(uri)} (looked for {path})")
    return path.read_bytes()


def read_buffers(header: dict[str, Any], binary: bytes | None, base: Path) -> list[bytes]:
    buffers = []
    for i, buffer in enumerate(_list(header, "buffers")):
        where = f"buffers[{i}]"
        if "uri" in buffer:
            data = uri_bytes(buffer["uri"], base, where)
        elif i == 0 and binary is not None:
            data = binary
        else:
            _fail(where, "no uri, and no GLB binary chunk to stand for it: missing buffer")
        length = buffer.get("byteLength", 0)
        if len(data) < length:
            _fail(where, f"holds {len(data)} bytes, its byteLength says {length}")
        buffers.append(data)
    return buffers


def _list(table: dict[str, Any], key: str) -> list[Any]:
    value = table.get(key, [])
    if not isinstance(value, list):
        _fail(key, f"expected an array, got {type(value).__name__}")
    return value


def _item(header: dict[str, Any], key: str, index: Any, where: str) -> dict[str, Any]:
    items = _list(header, key)
    if not isinstance(index, int) or not 0 <= index < len(items):
        _fail(where, f"refers to {key}[{index}], but the file has {len(items)} {key}")
    return items[index]


class _Images:
    """The file's images, each decoded once on first use, as RGBA8 Pillow images."""

    def __init__(self, header: dict[str, Any], buffers: list[bytes], path: Path) -> None:
        self.header, self.buffers, self.path = header, buffers, path
        self._decoded: dict[int, TextureImage] = {}

    def texture(self, info: dict[str, Any], where: str) -> TextureImage:
        """The image of a textureInfo (`where` names it)."""
        texture = _item(self.header, "textures", info.get("index"), f"{where}.index")
        source = texture.get("source")
        if source is None:
            _fail(f"textures[{info.get('index')}]", "no source image (only PNG and JPEG "
                  "sources are supported, not those of texture extensions)")
        if source not in self._decoded:
            self._decoded[source] = self._decode(source)
        return self._decoded[source]

    def _decode(self, index: int) -> TextureImage:
        where = f"images[{index}]"
        image = _item(self.header, "images", index, where)
        if "uri" in image:
            data, name = uri_bytes(image["uri"], self.path.parent, where), image["uri"]
        elif "bufferView" in image:
            view_index = image["bufferView"]
            view = _item(self.header, "bufferViews", view_index, f"{where}.bufferView")
            _item(self.header, "buffers", view.get("buffer"), f"bufferViews[{view_index}].buffer")
            buffer, start = self.buffers[view["buffer"]], view.get("byteOffset", 0)
            data, name = buffer[start:start + view.get("byteLength", 0)], f"image {index}"
        else:
            _fail(where, "neither a uri nor a bufferView: missing image")
        try:
            with Image.open(io.BytesIO(data)) as opened:
                pixels = opened.convert("RGBA")
        except Exception as error:  # Pillow raises many kinds for broken files
            _fail(where, f"cannot read the image {name[:60]}: {type(error).__name__}")
        return TextureImage(name=image.get("name", name[:60]), image=pixels, source=self.path)


# --- checks before decoding -----------------------------------------------------------


def _check(header: dict[str, Any]) -> None:
    version = str(header.get("asset", {}).get("version", ""))
    if not version.startswith("2."):
        _fail("asset.version", f"expected glTF 2.x, got {version or 'none'}")
    unsupported = [name for name in _list(header, "extensionsRequired")
                   if name not in SUPPORTED_EXTENSIONS]
    if unsupported:
        _fail("extensionsRequired", f"the file requires {', '.join(unsupported)}, which "
              f"tlight does not read (it reads {', '.join(SUPPORTED_EXTENSIONS)})")
    for i, mesh in enumerate(_list(header, "meshes")):
        for j, primitive in enumerate(mesh.get("primitives", [])):
            where = f"meshes[{i}].primitives[{j}]"
            mode = primitive.get("mode", _TRIANGLES)
            if mode != _TRIANGLES:
                _fail(f"{where}.mode", f"{mode} ({_MODE_NAMES.get(mode, 'unknown')}): only "
                      "triangles (mode 4) are supported")
            if "POSITION" not in primitive.get("attributes", {}):
                _fail(f"{where}.attributes", "no POSITION")


# --- materials ------------------------------------------------------------------------

_MATERIAL_TEXTURES = (("pbrMetallicRoughness", "baseColorTexture"),
                      ("pbrMetallicRoughness", "metallicRoughnessTexture"),
                      (None, "normalTexture"), (None, "emissiveTexture"))


def _texture_infos(material: dict[str, Any], where: str) -> dict[str, tuple[dict, str]]:
    """The textures tlight reads: name -> (textureInfo, its key path)."""
    infos = {}
    for parent, key in _MATERIAL_TEXTURES:
        table = material.get(parent, {}) if parent else material
        if key in table:
            infos[key] = (table[key], f"{where}.{parent}.{key}" if parent else f"{where}.{key}")
    return infos


def _uv_mapping(info: dict[str, Any]) -> tuple[int, tuple[float, ...]]:
    """(texCoord set, KHR_texture_transform as offset xy, rotation, scale xy)."""
    transform = info.get("extensions", {}).get("KHR_texture_transform", {})
    offset = transform.get("offset", [0.0, 0.0])
    scale = transform.get("scale", [1.0, 1.0])
    return (int(transform.get("texCoord", info.get("texCoord", 0))),
            (*map(float, offset), float(transform.get("rotation", 0.0)), *map(float, scale)))


def _material_uv_mapping(material: dict[str, Any], where: str
                        ) -> tuple[int, tuple[float, ...]] | None:
    """The one UV mapping all of a material's textures use (None: no texture). tlight
    keeps one UV set per mesh, so textures mapped differently are refused."""
    mappings = {key: _uv_mapping(info)
                for key, (info, _) in _texture_infos(material, where).items()}
    if len(set(mappings.values())) > 1:
        _fail(where, "its textures use different texCoord sets or KHR_texture_transforms "
              f"({', '.join(mappings)}): tlight maps one UV set per material")
    return next(iter(mappings.values()), None)


def _linear(image: Image.Image) -> np.ndarray:
    return srgb_to_linear(np.asarray(image.convert("RGB"), np.float64) / 255.0)


def _without_metal(albedo: TextureImage | None, metal_roughness: TextureImage,
                   metallic: float) -> TextureImage:
    """The albedo texture (white if none) x (1 - metallic x the metallicRoughnessTexture's
    blue channel), in linear space, re-encoded as sRGB at the larger of the two sizes."""
    size = max((metal_roughness.image.size, *([albedo.image.size] if albedo else [])),
               key=lambda s: s[0] * s[1])
    metal = np.asarray(metal_roughness.image.resize(size), np.float64)[..., 2:3] / 255.0
    colour = (_linear(albedo.image.resize(size)) if albedo is not None
              else np.ones((size[1], size[0], 3)))
    srgb = linear_to_srgb(colour * (1.0 - metallic * metal))
    pixels = Image.fromarray((np.clip(srgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8), "RGB")
    pixels.putalpha(albedo.image.resize(size).getchannel("A") if albedo is not None else 255)
    name = f"{albedo.name if albedo else 'white'} x (1 - metal of {metal_roughness.name})"
    return TextureImage(name=name, image=pixels, source=metal_roughness.source)


def _factor(table: dict[str, Any], key: str, default: list[float], where: str) -> np.ndarray:
    value = np.asarray(table.get(key, default), np.float64)
    if value.shape != (len(default),) or not np.isfinite(value).all() or (value < 0).any():
        _fail(f"{where}.{key}", f"expected {len(default)} non-negative numbers, "
              f"got {table.get(key)}")
    return value


def _alpha_cutoff(material: dict[str, Any], alpha: float, textured: bool,
                  where: str) -> float | None:
    """The Material.alpha_cutoff of alphaMode MASK, with the base colour factor's alpha
    folded in (texel alpha x alpha < cutoff <=> texel alpha < cutoff / alpha); None where
    nothing is cut. Without a base colour texture the whole surface is kept or cut: 2.0
    cuts it (no alpha reaches it; load_gltf drops such a surface where it has no texture
    at all)."""
    mode = material.get("alphaMode", "OPAQUE")
    if mode not in ("OPAQUE", "MASK", "BLEND"):
        _fail(f"{where}.alphaMode", f"expected OPAQUE, MASK or BLEND, got {mode!r}")
    if mode != "MASK":
        return None
    cutoff = float(material.get("alphaCutoff", 0.5))
    if (alpha < cutoff and not textured) or alpha == 0.0:
        return 2.0
    return cutoff / alpha if textured else None


def _material(header: dict[str, Any], index: int | None, images: _Images) -> Material:
    if index is None:
        return Material("default", np.array(_DEFAULT_ALBEDO, np.float32),
                        np.zeros(3, np.float32), None, None, double_sided=False)
    where = f"materials[{index}]"
    material = _item(header, "materials", index, where)
    pbr = material.get("pbrMetallicRoughness", {})
    base = _factor(pbr, "baseColorFactor", [1.0, 1.0, 1.0, 1.0], f"{where}.pbrMetallicRoughness")
    metallic = float(np.clip(pbr.get("metallicFactor", 1.0), 0.0, 1.0))
    infos = _texture_infos(material, where)
    albedo_texture = (images.texture(*infos["baseColorTexture"])
                      if "baseColorTexture" in infos else None)
    if "metallicRoughnessTexture" in infos and metallic > 0.0:
        # Metal varies over the surface: baked into the albedo texture (ALGORITHM.md does
        # not apply: this is the material model, not the T encoding).
        albedo_texture = _without_metal(albedo_texture,
                                        images.texture(*infos["metallicRoughnessTexture"]),
                                        metallic)
        albedo = base[:3]
    else:
        albedo = base[:3] * (1.0 - metallic)
    emission = _factor(material, "emissiveFactor", [0.0, 0.0, 0.0], where)
    strength = material.get("extensions", {}).get("KHR_materials_emissive_strength", {})
    emission = emission * float(strength.get("emissiveStrength", 1.0))
    normal_map = None
    if "normalTexture" in infos:
        info, info_where = infos["normalTexture"]
        normal_map = NormalMap("texture", float(info.get("scale", 1.0)), 0.0,
                               images.texture(info, info_where))
    return Material(
        name=material.get("name", f"material {index}"),
        albedo=np.clip(albedo, 0.0, 1.0).astype(np.float32),
        emission=emission.astype(np.float32),
        albedo_texture=albedo_texture,
        normal_map=normal_map,
        alpha_cutoff=_alpha_cutoff(material, float(base[3]), "baseColorTexture" in infos,
                                   where),
        emission_texture=(images.texture(*infos["emissiveTexture"])
                          if "emissiveTexture" in infos and emission.any() else None),
        double_sided=bool(material.get("doubleSided", False)),
    )


# --- nodes: world transforms, camera, lights ------------------------------------------


def _local_matrix(node: dict[str, Any]) -> np.ndarray:
    """A node's matrix, or translation x rotation (xyzw quaternion) x scale."""
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T  # column-major
    x, y, z, w = node.get("rotation", [0.0, 0.0, 0.0, 1.0])
    rotation = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    matrix = np.eye(4)
    matrix[:3, :3] = rotation * np.asarray(node.get("scale", [1.0, 1.0, 1.0]), np.float64)
    matrix[:3, 3] = node.get("translation", [0.0, 0.0, 0.0])
    return matrix


def _node_world_matrices(header: dict[str, Any]) -> list[tuple[int, np.ndarray]]:
    """(node index, world matrix) of every node of the default scene, depth first."""
    scenes = _list(header, "scenes")
    if not scenes:
        return []
    roots = _item(header, "scenes", header.get("scene", 0), "scene").get("nodes", [])
    out: list[tuple[int, np.ndarray]] = []
    stack = [(index, np.eye(4)) for index in reversed(roots)]
    while stack:
        index, parent = stack.pop()
        if len(out) > len(_list(header, "nodes")):
            _fail("nodes", "the hierarchy has a cycle")
        node = _item(header, "nodes", index, "scenes.nodes")
        world = parent @ _local_matrix(node)
        out.append((index, world))
        stack.extend((child, world) for child in reversed(node.get("children", [])))
    return out


def _camera(header: dict[str, Any], nodes: list[tuple[int, np.ndarray]]) -> Camera | None:
    """The perspective camera of lowest index that a node places (orthographic ones are
    skipped: the renderer has only perspective projection)."""
    placed = []
    for index, world in nodes:
        camera_index = header["nodes"][index].get("camera")
        if camera_index is None:
            continue
        camera = _item(header, "cameras", camera_index, f"nodes[{index}].camera")
        if camera.get("type") == "perspective":
            placed.append((camera_index, camera["perspective"], world))
    if not placed:
        return None
    _, perspective, world = min(placed, key=lambda item: item[0])
    position = world[:3, 3]
    forward = world[:3, :3] @ np.array([0.0, 0.0, -1.0])
    up = world[:3, :3] @ np.array([0.0, 1.0, 0.0])
    near = float(perspective.get("znear", 0.01))
    return Camera(position.astype(np.float32),
                  (position + forward / np.linalg.norm(forward)).astype(np.float32),
                  (up / np.linalg.norm(up)).astype(np.float32),
                  math.degrees(float(perspective["yfov"])), near,
                  float(perspective.get("zfar", max(1000.0, 1000.0 * near))))


def _lights(header: dict[str, Any], nodes: list[tuple[int, np.ndarray]],
            extent: float) -> tuple[Sun | None, list[SphereLight]]:
    """KHR_lights_punctual: a directional light is the sun (its intensity in lux taken as
    the irradiance), a point light a sphere of _POINT_LIGHT_RADIUS x the scene's diagonal
    with the file's intensity (candela: W/sr here), a spot light is refused."""
    lights = header.get("extensions", {}).get("KHR_lights_punctual", {}).get("lights", [])
    sun, spheres = None, []
    for index, world in nodes:
        extension = header["nodes"][index].get("extensions", {}).get("KHR_lights_punctual")
        if extension is None:
            continue
        where = f"nodes[{index}].extensions.KHR_lights_punctual.light"
        light_index = extension.get("light")
        if not isinstance(light_index, int) or not 0 <= light_index < len(lights):
            _fail(where, f"refers to light {light_index}, but the file has {len(lights)}")
        light = lights[light_index]
        kind = light.get("type")
        power = (np.asarray(light.get("color", [1.0, 1.0, 1.0]), np.float64)
                 * float(light.get("intensity", 1.0)))
        if kind == "directional":
            if sun is not None:
                _fail(where, "a second directional light: tlight has one sun")
            toward = world[:3, :3] @ np.array([0.0, 0.0, 1.0])  # lights shine along -z
            sun = Sun((toward / np.linalg.norm(toward)).astype(np.float32),
                      power.astype(np.float32), 0.27)
        elif kind == "point":
            radius = max(_POINT_LIGHT_RADIUS * extent, 1e-3)
            # A sphere of radiance L has intensity L x pi r^2 in every direction.
            spheres.append(SphereLight(world[:3, 3].astype(np.float32), radius,
                                       (power / (math.pi * radius * radius)).astype(np.float32)))
        else:
            _fail(f"KHR_lights_punctual.lights[{light_index}]", f"a {kind} light: tlight "
                  "reads directional and point lights only")
    return sun, spheres


# --- geometry -------------------------------------------------------------------------


def _decoder_header(header: dict[str, Any]) -> dict[str, Any]:
    """The header as trimesh decodes it: each primitive given a material of its own named
    'tlight <mesh> <primitive>' (so that each decoded geometry says where it came from, and
    trimesh keeps UVs, which it reads only for primitives with a material), no images
    (read here instead), TEXCOORD_0 replaced by the set the material's textures use, and
    buffers named for a dictionary resolver."""
    decoder = {key: value for key, value in header.items()
               if key not in ("images", "textures", "samplers", "materials")}
    decoder["buffers"] = [{**buffer, "uri": f"buffer{i}"}
                          for i, buffer in enumerate(_list(header, "buffers"))]
    materials, meshes = [], []
    for i, mesh in enumerate(_list(header, "meshes")):
        primitives = []
        for j, primitive in enumerate(mesh.get("primitives", [])):
            attributes = dict(primitive["attributes"])
            mapping = _primitive_uv_mapping(header, primitive)
            if mapping is not None:
                key = f"TEXCOORD_{mapping[0]}"
                if key not in attributes:
                    _fail(f"meshes[{i}].primitives[{j}]", f"its material's textures use "
                          f"{key}, which the primitive does not have")
                attributes["TEXCOORD_0"] = attributes[key]
            primitives.append({**primitive, "attributes": attributes,
                               "material": len(materials)})
            materials.append({"name": f"tlight {i} {j}"})
        meshes.append({**mesh, "primitives": primitives})
    decoder["meshes"], decoder["materials"] = meshes, materials
    return decoder


def _primitive_uv_mapping(header: dict[str, Any], primitive: dict[str, Any]
                          ) -> tuple[int, tuple[float, ...]] | None:
    index = primitive.get("material")
    if index is None:
        return None
    where = f"materials[{index}]"
    return _material_uv_mapping(_item(header, "materials", index, where), where)


def _transform_uvs(uvs: np.ndarray, transform: tuple[float, ...]) -> np.ndarray:
    """KHR_texture_transform on UVs that trimesh flipped to v up: flipped back to glTF's
    v down, offset + rotation x scale x uv as the extension defines it, flipped again."""
    ox, oy, rotation, sx, sy = transform
    u, v = uvs[:, 0].astype(np.float64) * sx, (1.0 - uvs[:, 1].astype(np.float64)) * sy
    c, s = math.cos(rotation), math.sin(rotation)
    return np.stack([c * u + s * v + ox, 1.0 - (-s * u + c * v + oy)], axis=1).astype(np.float32)


def _decode(header: dict[str, Any], buffers: list[bytes]) -> trimesh.Scene:
    """trimesh's Scene of the file's geometry (see _decoder_header)."""
    import trimesh

    decoder = _decoder_header(header)
    resolver = {f"buffer{i}": data for i, data in enumerate(buffers)}
    try:
        return trimesh.load_scene(io.BytesIO(json.dumps(decoder).encode()), file_type="gltf",
                                  resolver=resolver, process=False)
    except Exception as error:  # trimesh raises many kinds for malformed accessors
        text = " ".join(str(error).split())
        _fail("", f"cannot decode the geometry: {type(error).__name__}"
              + (f": {text}" if text else ""))


def _world_mesh(name: str, geometry: trimesh.Trimesh, matrix: np.ndarray,
                uvs: np.ndarray | None, material: int, where: str) -> Mesh | None:
    """One placed primitive in world space; None when every face has zero area."""
    positions = np.asarray(geometry.vertices, np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
    normals = np.asarray(geometry.vertex_normals, np.float64) @ np.linalg.inv(matrix[:3, :3])
    if not (np.isfinite(positions).all() and np.isfinite(normals).all()
            and (uvs is None or np.isfinite(uvs).all())):
        _fail(where, "non-finite vertex data (NaN or Inf)")
    indices = np.asarray(geometry.faces, np.int64)
    if np.linalg.det(matrix[:3, :3]) < 0:  # a mirroring node: its front faces turn around
        indices = indices[:, ::-1]
    if len(indices) and (indices.min() < 0 or indices.max() >= len(positions)):
        _fail(where, "an index beyond the vertices")
    indices = nonzero_area_faces(positions, indices)
    if len(indices) == 0:
        return None
    positions = positions.astype(np.float32)
    return Mesh(name=name, positions=positions,
                normals=_unit_normals(normals, positions, indices),
                uvs=uvs, indices=indices.astype(np.uint32), material=material,
                transform=Transform(np.zeros(3, np.float32), np.zeros(3, np.float32),
                                    np.ones(3, np.float32)))


def load_gltf(path: Path, camera_and_lights: bool = True) -> GltfContent:
    """The file's content (without camera and lights unless `camera_and_lights`);
    SceneError with one line '<glTF key>: <problem>' otherwise (the caller names the
    file)."""
    header, binary = read_header(path)
    _check(header)
    buffers = read_buffers(header, binary, path.parent)
    images = _Images(header, buffers, path)
    decoded = _decode(header, buffers)
    materials: list[Material] = []
    material_slot: dict[int | None, int] = {}
    meshes: list[Mesh] = []
    for node_name in decoded.graph.nodes_geometry:
        matrix, geometry_name = decoded.graph[node_name]
        geometry = decoded.geometry[geometry_name]
        _, mesh_index, primitive_index = geometry.visual.material.name.split()
        where = f"meshes[{mesh_index}].primitives[{primitive_index}]"
        primitive = header["meshes"][int(mesh_index)]["primitives"][int(primitive_index)]
        material_index = primitive.get("material")
        if material_index not in material_slot:
            material_slot[material_index] = len(materials)
            materials.append(_material(header, material_index, images))
        material = materials[material_slot[material_index]]
        if material.alpha_cutoff is not None and material.albedo_texture is None:
            continue  # alphaMode MASK cuts all of it (_alpha_cutoff)
        mapping = _primitive_uv_mapping(header, primitive)
        uvs = getattr(geometry.visual, "uv", None)
        if uvs is not None and mapping is not None:
            uvs = _transform_uvs(np.asarray(uvs), mapping[1])
        mesh = _world_mesh(f"{path.stem}/{geometry_name}", geometry, np.asarray(matrix),
                           None if uvs is None else np.asarray(uvs, np.float32),
                           material_slot[material_index], where)
        if mesh is not None:
            meshes.append(mesh)
    if not meshes:
        _fail("meshes", "the file's default scene places no triangles")
    if not camera_and_lights:
        return GltfContent(tuple(materials), tuple(meshes), None, None, ())
    nodes = _node_world_matrices(header)
    sun, spheres = _lights(header, nodes, _bounds_diagonal(meshes))
    return GltfContent(tuple(materials), tuple(meshes), _camera(header, nodes), sun,
                       tuple(spheres))


# --- a scene without a TOML -----------------------------------------------------------


def _bounds_diagonal(meshes: tuple[Mesh, ...] | list[Mesh]) -> float:
    low, high = _bounds(meshes)
    return float(np.linalg.norm(high - low))


def _bounds(meshes: tuple[Mesh, ...] | list[Mesh]) -> tuple[np.ndarray, np.ndarray]:
    points = np.concatenate([mesh.positions for mesh in meshes]).astype(np.float64)
    return points.min(axis=0), points.max(axis=0)


FRAMING_FOV_DEG = 40.0
# Where a framing camera looks from: in front (+z, glTF's front), a little right and above.
_FRAMING_DIRECTION = np.array([0.35, 0.35, 1.0]) / np.linalg.norm([0.35, 0.35, 1.0])


def framing_camera(meshes: tuple[Mesh, ...]) -> Camera:
    """A camera whose view holds the meshes' bounding sphere, with a margin of 10%."""
    low, high = _bounds(meshes)
    center = (low + high) / 2.0
    radius = max(float(np.linalg.norm(high - low)) / 2.0, 1e-3)
    distance = 1.1 * radius / math.sin(math.radians(FRAMING_FOV_DEG) / 2.0)
    return Camera((center + distance * _FRAMING_DIRECTION).astype(np.float32),
                  center.astype(np.float32), np.array([0.0, 1.0, 0.0], np.float32),
                  FRAMING_FOV_DEG, 0.01 * distance, 10.0 * (distance + radius))


# The sky of a glTF file rendered on its own: a bright overcast gradient, so that a file
# without lights is lit from everywhere (a glTF file has no sky of its own).
DEFAULT_SKY = Sky("gradient", np.array([0.6, 0.7, 0.9], np.float32),
                  np.array([0.9, 0.9, 0.9], np.float32), np.array([0.3, 0.28, 0.25], np.float32))


def gltf_scene(path: Path, settings: RenderSettings) -> Scene:
    """A glTF file as a whole scene: its camera (or framing_camera), its lights, and
    DEFAULT_SKY."""
    content = load_gltf(path)
    return Scene(path=path, camera=content.camera or framing_camera(content.meshes),
                 materials=content.materials, meshes=content.meshes, quad_lights=(),
                 sphere_lights=content.sphere_lights, sun=content.sun, sky=DEFAULT_SKY,
                 settings=settings)


def toml_meshes(path: Path, where: str, transform: Transform, material: int | None,
                materials: list[Material]) -> tuple[Mesh, ...]:
    """A TOML [[meshes]] table's glTF file: its meshes placed by `transform` after their
    node transforms, with TOML material `material`, or with the file's own materials
    (appended to `materials`) where None. The file's cameras and lights are not read:
    the TOML's are the scene's."""
    try:
        content = load_gltf(path, camera_and_lights=False)
    except SceneError as error:
        fail(where, f"{path.name}: {error}")
    offset = len(materials)
    if material is None:
        materials.extend(content.materials)
    return tuple(dataclasses.replace(
        mesh, transform=transform,
        material=offset + mesh.material if material is None else material)
        for mesh in content.meshes)
