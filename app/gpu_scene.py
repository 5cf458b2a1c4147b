"""The scene on the GPU: vertex buffers for rasterisation, and BVH, materials and lights
as storage buffers for ray tracing (world space, rebuilt only when something moves)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import moderngl
import numpy as np
from PIL import Image

from app.bvh import Bvh, build_bvh
from app.gl.shaders import ProgramCache
from app.images import rgba8_image
from app.scene import Material, Mesh, QuadLight, Scene, SceneError, SphereLight, TextureImage
from app.shared import (
    BOUNCE_TEXTURE_MAX_SIZE,
    BVH_TEXTURE_WIDTH,
    MATERIAL_KINDS,
    SSBO_BINDINGS,
    srgb_to_linear,
)
from app.tmath import LUMA

if TYPE_CHECKING:
    import trimesh


@dataclass
class GpuMesh:
    """One draw: buffers, its material and the mesh id written to the G-buffer."""

    mesh_id: int
    material: Material
    positions: moderngl.Buffer
    normals: moderngl.Buffer
    uvs: moderngl.Buffer
    indices: moderngl.Buffer
    source: Mesh | None          # None for light geometry (static, world space)
    one_sided_emitter: bool      # quad lights emit only on their front face
    albedo_texture: moderngl.Texture | None = None
    normal_texture: moderngl.Texture | None = None
    emission_texture: moderngl.Texture | None = None
    light: QuadLight | SphereLight | None = None  # the area light this geometry draws

    def model_at(self, time: float) -> np.ndarray:
        """Object to world; light geometry is world space at the light's static position
        and is translated by how far its keyframes moved it."""
        if self.source is not None:
            return self.source.transform.matrix_at(time)
        model = np.eye(4)
        if self.light is not None:
            model[:3, 3] = self.light.offset_at(time)
        return model

    def emission_at(self, time: float) -> np.ndarray:
        """The emission the G-buffer draws: a light's radiance at `time` (keyframes)."""
        if self.light is not None:
            return self.light.radiance_at(time)
        return self.material.emission


def _luma(rgb: np.ndarray) -> float:
    return float(np.dot(LUMA, rgb))


def _read_image(path: Path | TextureImage) -> Image.Image:
    if isinstance(path, TextureImage):  # decoded already (a glTF file's image)
        return path.image
    try:
        return rgba8_image(path)  # 16-bit and float images scaled, not clipped
    except OSError as exc:
        raise SceneError(f"{path}: cannot read image ({exc})") from None


def _ray_emission(material: Material) -> np.ndarray:
    """The radiance rays see on the material: its emission, times its emission texture's
    mean linear colour (the material row holds one radiance; the G-buffer draws the
    texture)."""
    if material.emission_texture is None:
        return material.emission
    texels = np.asarray(_read_image(material.emission_texture), np.float64)[..., :3] / 255.0
    return material.emission * srgb_to_linear(texels).mean(axis=(0, 1))


def _gl_rows(image: Image.Image) -> np.ndarray:
    """RGBA8 pixels with the rows flipped for GL (v = 0 at the bottom)."""
    return np.asarray(image.transpose(Image.Transpose.FLIP_TOP_BOTTOM))


def _load_texture(ctx: moderngl.Context, path) -> moderngl.Texture:
    """A mipmapped RGBA8 texture (rows flipped for GL)."""
    image = _read_image(path)
    texture = ctx.texture(image.size, 4, _gl_rows(image).tobytes())
    texture.build_mipmaps()
    texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
    return texture


def _icosphere(radius: float) -> trimesh.Trimesh:
    import trimesh  # here, not at the top: its import is 0.5 s of start-up

    return trimesh.creation.icosphere(subdivisions=3, radius=radius)


def _light_meshes(scene: Scene) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, bool,
                                               QuadLight | SphereLight]]:
    """Rasterisable geometry of the lights at their static positions: (positions, normals,
    indices, one-sided, the light)."""
    out = []
    for quad in scene.quad_lights:
        c, u, v = quad.corner, quad.edge_u, quad.edge_v
        positions = np.array([c, c + u, c + u + v, c + v], np.float32)
        normal = np.cross(u, v)
        normals = np.repeat((normal / np.linalg.norm(normal))[None], 4, axis=0)
        out.append((positions, normals.astype(np.float32),
                    np.array([[0, 1, 2], [0, 2, 3]], np.uint32), True, quad))
    for sphere in scene.sphere_lights:
        ico = _icosphere(float(sphere.radius))
        out.append(((ico.vertices + sphere.center).astype(np.float32),
                    ico.vertex_normals.astype(np.float32), ico.faces.astype(np.uint32), False,
                    sphere))
    return out


def _slot_uvs(uvs: np.ndarray, alpha_cutoffs: np.ndarray, order: np.ndarray) -> bytes:
    """Per BVH slot two vec4: (uv0, uv1), (uv2, alpha cutoff, 0) of triangle order[slot]
    (lighting.comp triangle_uv, alpha_cut; cutoff 0: opaque)."""
    packed = np.zeros((len(order), 8), np.float32)
    packed[:, :6] = uvs[order].reshape(-1, 6)
    packed[:, 6] = alpha_cutoffs[order]
    return packed.tobytes()


class GpuScene:
    def __init__(self, ctx: moderngl.Context, scene: Scene) -> None:
        self.ctx = ctx
        self.scene = scene
        self.meshes: list[GpuMesh] = []
        # Per material: its textures, loaded once.
        self._textures: dict[tuple[int, str], moderngl.Texture] = {}
        for i in range(len(scene.materials)):
            self._load_material_textures(i)
        # Material index -> its layer in albedo_layers (materials with an albedo texture).
        self.albedo_layer = {i: layer for layer, i in enumerate(
            i for i, m in enumerate(scene.materials) if m.albedo_texture is not None)}
        self._albedo_layers: moderngl.TextureArray | None = None
        self._environment: moderngl.Texture | None = None
        self._environment_cdf: moderngl.Buffer | None = None
        for index, mesh in enumerate(scene.meshes):
            self.meshes.append(self._upload_mesh(index, mesh))
        self._light_geometry = _light_meshes(scene)
        self._add_light_geometry()
        self.materials = ctx.buffer(self._material_block(0.0))
        self.lights = ctx.buffer(self._light_block(0.0))
        self._lights_time = 0.0
        self.extent = self._scene_extent()
        # bvh_textures, and u_bvh_uvs where albedo_layer is not empty (_slot_uvs)
        self.bvh: dict[str, moderngl.Texture] = {}
        self._bvh_time: float | None = None
        self.animated_geometry = (any(m.transform.animated for m in scene.meshes)
                                  or scene.lights_animated)
        self.triangle_count = 0

    # --- rasterisation -------------------------------------------------------------------
    def _buffers(self, positions, normals, uvs, indices):
        uvs = np.zeros((len(positions), 2), np.float32) if uvs is None else uvs
        return (self.ctx.buffer(np.ascontiguousarray(positions, np.float32).tobytes()),
                self.ctx.buffer(np.ascontiguousarray(normals, np.float32).tobytes()),
                self.ctx.buffer(np.ascontiguousarray(uvs, np.float32).tobytes()),
                self.ctx.buffer(np.ascontiguousarray(indices, np.uint32).tobytes()))

    def _upload_mesh(self, index: int, mesh: Mesh) -> GpuMesh:
        material = self.scene.materials[mesh.material]
        gpu = GpuMesh(index, material, *self._buffers(mesh.positions, mesh.normals, mesh.uvs,
                                                      mesh.indices), mesh, False)
        needs_uv = material.albedo_texture is not None or material.emission_texture is not None or (
            material.normal_map is not None and material.normal_map.kind == "texture")
        if needs_uv and mesh.uvs is None:
            raise SceneError(f"{self.scene.path}: meshes[{index}]: material {material.name!r} "
                             "uses a texture but the mesh has no UVs")
        gpu.albedo_texture = self._textures.get((mesh.material, "albedo"))
        gpu.normal_texture = self._textures.get((mesh.material, "normal"))
        gpu.emission_texture = self._textures.get((mesh.material, "emission"))
        return gpu

    def _load_material_textures(self, index: int) -> None:
        material = self.scene.materials[index]
        if material.albedo_texture is not None:
            self._textures[index, "albedo"] = _load_texture(self.ctx, material.albedo_texture)
        if material.normal_map is not None and material.normal_map.kind == "texture":
            self._textures[index, "normal"] = _load_texture(self.ctx, material.normal_map.texture)
        if material.emission_texture is not None:
            self._textures[index, "emission"] = _load_texture(self.ctx, material.emission_texture)

    def albedo_layers(self) -> moderngl.TextureArray:
        """Every albedo texture, resized to one size, as one sRGB-encoded RGBA8 texture
        array (layer = albedo_layer[material]), for bounce hits (lighting.comp). An array
        rather than an atlas: each layer wraps (REPEAT) on its own, with no bleeding between
        neighbours; and its layer is a coordinate, which GLSL 4.3 lets vary per invocation,
        where an array of samplers would need a uniform index. No mipmaps: a bounce ray
        reads level 0 at one point of its hit, which averages to the texture over the
        pixel's many rays. Built on first use."""
        if self._albedo_layers is None:
            images = [_read_image(self.scene.materials[i].albedo_texture)
                      for i in self.albedo_layer]
            size = tuple(min(max(image.size[k] for image in images), BOUNCE_TEXTURE_MAX_SIZE)
                         for k in (0, 1))
            pixels = np.stack([_gl_rows(image.resize(size, Image.Resampling.BILINEAR))
                               if image.size != size else _gl_rows(image) for image in images])
            self._albedo_layers = self.ctx.texture_array((*size, len(images)), 4,
                                                         pixels.tobytes())
            self._albedo_layers.filter = (moderngl.LINEAR, moderngl.LINEAR)
        return self._albedo_layers

    def _add_light_geometry(self) -> None:
        for positions, normals, indices, one_sided, light in self._light_geometry:
            material = Material(name="light", albedo=np.zeros(3, np.float32),
                                emission=np.asarray(light.radiance, np.float32),
                                albedo_texture=None, normal_map=None)
            self.meshes.append(GpuMesh(len(self.meshes), material,
                                       *self._buffers(positions, normals, None, indices),
                                       None, one_sided, light=light))

    def sky_uniforms(self) -> dict[str, object]:
        sky = self.scene.sky
        if sky is None:
            return {}
        if sky.environment is not None:
            return {"u_environment_rotation": sky.environment.rotation_deg / 360.0}
        return {"u_sky_zenith": tuple(sky.zenith), "u_sky_horizon": tuple(sky.horizon),
                "u_sky_ground": tuple(sky.ground)}

    def environment_texture(self) -> moderngl.Texture:
        """The environment sky's radiance (times intensity) as an RGBA32F texture, row 0 the
        image's top (shaders/include/environment.glsl): bilinear, repeating along u (the
        azimuth wraps), clamped along v. Uploaded on first use."""
        environment = self.scene.sky.environment if self.scene.sky is not None else None
        assert environment is not None, "the scene's sky is not an environment"
        if self._environment is None:
            height, width, _ = environment.radiance.shape
            rgba = np.concatenate([environment.radiance,
                                   np.ones((height, width, 1), np.float32)], axis=2)
            self._environment = self.ctx.texture((width, height), 4, rgba.tobytes(), dtype="f4")
            self._environment.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self._environment.repeat_x, self._environment.repeat_y = True, False
        return self._environment

    def environment_cdf(self, programs: ProgramCache) -> moderngl.Buffer:
        """The environment's sampling CDFs (layout: shaders/include/environment_sampling.glsl),
        built on the GPU from the texture on first use: per row in parallel, then the
        marginal over the rows (shaders/environment/environment_cdf.comp)."""
        if self._environment_cdf is None:
            texture = self.environment_texture()
            width, height = texture.size
            self._environment_cdf = self.ctx.buffer(reserve=4 * height * (width + 1))
            self._environment_cdf.bind_to_storage_buffer(SSBO_BINDINGS["ENVIRONMENT_CDF"])
            texture.use(0)
            for rows in (1, 0):
                program = programs.compute("environment/environment_cdf.comp", {"ROWS": rows})
                program["u_environment"].value = 0
                program.run((height + 63) // 64 if rows else 1)
                self.ctx.memory_barrier()
        return self._environment_cdf

    # --- ray tracing ---------------------------------------------------------------------
    def _material_block(self, time: float) -> bytes:
        """Per material index: (albedo, MATERIAL_KIND_SURFACE), (emission, albedo texture's
        layer in albedo_layers or -1); then one row per area light, in the light buffer's
        order: (0, MATERIAL_KIND_LIGHT), (radiance, -1). A ray that hits a light stops
        there (lighting.comp)."""
        surface = float(MATERIAL_KINDS.index("surface"))
        light = float(MATERIAL_KINDS.index("light"))
        rows = [np.concatenate([[*m.albedo, surface],
                                [*_ray_emission(m), float(self.albedo_layer.get(i, -1))]])
                for i, m in enumerate(self.scene.materials)]
        rows += [np.concatenate([[0.0, 0.0, 0.0, light], [*area.radiance_at(time), -1.0]])
                 for *_, area in self._light_geometry]
        return np.asarray(rows or [np.zeros(8)], np.float32).tobytes()

    def light_material(self, light: int) -> int:
        """The material row of area light `light` (quads first, then spheres)."""
        return len(self.scene.materials) + light

    def area_light_power(self) -> np.ndarray:
        """What light sampling picks lights by (power = luma x area), from each light's
        brightest radiance over its keyframes: the same at every time, so that a light
        switching off does not change which light the other pixels' random numbers pick
        (A-SVGF's re-shaded samples rely on it); an off light is picked and gives 0."""
        def brightest(light: QuadLight | SphereLight) -> float:
            return max([_luma(light.radiance),
                        *(_luma(key.values[1]) for key in light.keyframes)])

        quads = [brightest(q) * np.linalg.norm(np.cross(q.edge_u, q.edge_v))
                 for q in self.scene.quad_lights]
        spheres = [brightest(s) * 4.0 * np.pi * s.radius ** 2
                   for s in self.scene.sphere_lights]
        return np.maximum(np.array(quads + spheres, np.float64), 1e-12)

    def _light_block(self, time: float) -> bytes:
        """Area lights at `time` (their keyframes), quads first: 4 vec4 each (see
        shaders/include/lights.glsl)."""
        power = self.area_light_power()
        cdf = np.cumsum(power) / power.sum() if len(power) else power
        rows = []
        for i, q in enumerate(self.scene.quad_lights):
            area = np.linalg.norm(np.cross(q.edge_u, q.edge_v))
            rows.append([*q.position_at(time), area, *q.edge_u, 0, *q.edge_v, 0,
                         *q.radiance_at(time), cdf[i]])
        offset = len(self.scene.quad_lights)
        for i, s in enumerate(self.scene.sphere_lights):
            rows.append([*s.position_at(time), s.radius, 0, 0, 0, 0, 0, 0, 0, 0,
                         *s.radiance_at(time), cdf[offset + i]])
        if rows:
            rows[-1][-1] = 1.0  # guard the last bin against rounding
        return np.asarray(rows or [np.zeros(16)], np.float32).tobytes()

    def _scene_extent(self) -> float:
        points = [mesh.transform.matrix_at(0.0)[:3, :3] @ mesh.positions.T
                  + mesh.transform.matrix_at(0.0)[:3, 3:4] for mesh in self.scene.meshes]
        if not points:
            return 1.0
        cloud = np.concatenate(points, axis=1)
        return float(max(np.linalg.norm(cloud.max(axis=1) - cloud.min(axis=1)), 1e-6))

    def world_triangles(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        """Every triangle rays can hit, world space, and its material row: the meshes', then
        the area lights' (the quads, and each sphere as the icosphere the G-buffer draws),
        so that lights occlude like any geometry."""
        tris, materials = [], []
        for mesh in self.scene.meshes:
            m = mesh.transform.matrix_at(time)
            world = mesh.positions.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
            tris.append(world[mesh.indices])
            materials.append(np.full(len(mesh.indices), mesh.material, np.int32))
        for light, (positions, _, indices, _, area) in enumerate(self._light_geometry):
            tris.append((positions.astype(np.float64) + area.offset_at(time))[indices])
            materials.append(np.full(len(indices), self.light_material(light), np.int32))
        if not tris:
            return np.zeros((0, 3, 3), np.float32), np.zeros(0, np.int32)
        return np.concatenate(tris).astype(np.float32), np.concatenate(materials)

    def triangle_uvs(self) -> np.ndarray:
        """(F, 3, 2) UVs of world_triangles' triangles, in the same order (0 where a mesh
        has none, and for lights)."""
        uvs = [np.zeros((len(mesh.indices), 3, 2), np.float32) if mesh.uvs is None
               else mesh.uvs[mesh.indices] for mesh in self.scene.meshes]
        uvs += [np.zeros((len(indices), 3, 2), np.float32)
                for _, _, indices, _, _ in self._light_geometry]
        return np.concatenate(uvs).astype(np.float32) if uvs else np.zeros((0, 3, 2), np.float32)

    def triangle_alpha_cutoffs(self) -> np.ndarray:
        """(F,) Material.alpha_cutoff of world_triangles' triangles, 0 where opaque."""
        cutoffs = [np.full(len(mesh.indices), self.scene.materials[mesh.material].alpha_cutoff
                           or 0.0, np.float32) for mesh in self.scene.meshes]
        cutoffs += [np.zeros(len(indices), np.float32)
                    for _, _, indices, _, _ in self._light_geometry]
        return np.concatenate(cutoffs) if cutoffs else np.zeros(0, np.float32)

    def update_lights(self, time: float) -> None:
        """The lights buffer and the lights' material rows at `time`, where lights have
        keyframes (written only when the time changed)."""
        if not self.scene.lights_animated or self._lights_time == time:
            return
        self.lights.write(self._light_block(time))
        self.materials.write(self._material_block(time))
        self._lights_time = time

    def update_bvh(self, time: float) -> None:
        """Build the BVH once, or again each frame when geometry is animated."""
        if self._bvh_time is not None and (not self.animated_geometry or self._bvh_time == time):
            return
        triangles, materials = self.world_triangles(time)
        self.triangle_count = len(triangles)
        for texture in self.bvh.values():
            texture.release()
        if len(triangles) == 0:  # nothing to hit: a zero-area triangle is never hit
            triangles, materials = np.zeros((1, 3, 3), np.float32), np.zeros(1, np.int32)
        bvh = build_bvh(triangles)
        self.bvh = bvh_textures(self.ctx, bvh, materials)
        if self.albedo_layer:
            self.bvh["u_bvh_uvs"] = bvh_texture(self.ctx, _slot_uvs(
                self.triangle_uvs(), self.triangle_alpha_cutoffs(), bvh.order))
        self._bvh_time = time

    def release(self) -> None:
        for mesh in self.meshes:
            for buffer in (mesh.positions, mesh.normals, mesh.uvs, mesh.indices):
                buffer.release()
        for obj in [*self._textures.values(), self.materials, self.lights, *self.bvh.values(),
                    self._albedo_layers, self._environment,
                    self._environment_cdf]:
            if obj is not None:
                obj.release()


def bvh_texture(ctx: moderngl.Context, data: bytes) -> moderngl.Texture:
    """`data` (a multiple of 16 bytes) as an rgba32ui texture of BVH_TEXTURE_WIDTH texels a
    row in its byte order, the last row padded with zeros (shaders/include/bvh.glsl)."""
    words = np.frombuffer(data, np.uint32)
    rows = max(1, -(-len(words) // (4 * BVH_TEXTURE_WIDTH)))
    texels = np.zeros(rows * BVH_TEXTURE_WIDTH * 4, np.uint32)
    texels[:len(words)] = words
    texture = ctx.texture((BVH_TEXTURE_WIDTH, rows), 4, texels.tobytes(), dtype="u4")
    texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
    return texture


def bvh_textures(ctx: moderngl.Context, bvh: Bvh,
                 materials: np.ndarray | None = None) -> dict[str, moderngl.Texture]:
    """The BVH's nodes and triangles (Bvh.node_buffer, triangle_buffer) as bvh.glsl's
    sampler uniforms read them."""
    return {"u_bvh_nodes": bvh_texture(ctx, bvh.node_buffer()),
            "u_bvh_triangles": bvh_texture(ctx, bvh.triangle_buffer(materials))}
