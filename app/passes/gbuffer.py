"""G-buffer raster pass: every mesh and light drawn once into eight targets (GL's least
GL_MAX_DRAW_BUFFERS)."""

from __future__ import annotations

import moderngl
import numpy as np

from app.camera import gl_matrix
from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuMesh, GpuScene
from app.passes.base import FrameState, Pass, Resource, TexturePool, bind_samplers, set_uniforms
from app.shared import enum_define

# The targets that hold a unit vector as include/octahedral.glsl's normal_texel: the host
# reads them decoded (Renderer.read, app/packing.py).
OCTAHEDRAL_NORMALS = ("normal_geometric", "normal_shading")
# include/edges.glsl's texel, read by the temporal, variance, a-trous and gradient passes.
EDGES_FORMAT = "rgba16f"


class GBufferPass(Pass):
    name = "gbuffer"
    inputs: dict[str, str] = {}
    outputs = {
        "position": Resource("rgba32f", "world position for ray origins: fp16 would misplace "
                             "them by centimetres; w = mesh id + 1 (exact in fp32)"),
        "normal_geometric": Resource("rg16", "unit vector, octahedral at 16 bits a "
                                     "coordinate (include/octahedral.glsl): within 0.004 "
                                     "degrees, finer than fp16 xyz (0.02) in half the bytes; "
                                     "unsigned normalised, as llvmpipe clamps snorm output"),
        "normal_shading": Resource("rg16", "as normal_geometric, with normal-map detail"),
        "albedo": Resource("rgb10_a2", "reflectance in [0, 1], read only by the resolve's "
                           "product (and the EXR): 10 bits linear, rounded by the shader (a "
                           "truncating driver darkened the helmet 1.5%), within 0.1% at 0.5 "
                           "and 2.4% at 0.02; sRGB 8 bits was 0.6% off at 0.5"),
        "emission": Resource("r11f_g11f_b10f", "linear radiance (HDR), added as is by the "
                             "resolve: 6 and 5 mantissa bits, rounded to the nearest by the "
                             "shader (llvmpipe truncated: 0.5-1.1% dark on average), within "
                             "0.8% (red, green) and 1.6% (blue)"),
        "edges": Resource(EDGES_FORMAT, "what the edge stops and the reprojection read of a "
                          "tap, in one fetch (include/edges.glsl): the view depth as two "
                          "halves (within 2^-21 of it: the depth stop divides far depth "
                          "differences by a small derivative; the EXR's depth layer), the "
                          "geometric normal (octahedral, 12 bits a coordinate: within 0.06 "
                          "degrees) and a mesh class (id mod 224) as two; half floats, not "
                          "rg32f, so that an rgba16f signal can take last frame's"),
        "depth_derivative": Resource("r16f", "the view depth's screen derivative, the depth "
                                     "stop's scale (temporal, variance, a-trous centres): "
                                     "a relative 2^-11, rounded by the shader, is far finer "
                                     "than the stop's sigma_z needs"),
        "motion": Resource("rg16f", "pixel offsets, |x| < 65504"),
        "depth": Resource("depth", "z-buffer"),
    }
    _COLOR_TARGETS = ("position", "normal_geometric", "normal_shading", "albedo", "emission",
                      "edges", "depth_derivative", "motion")

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, scene: GpuScene,
                 motion_vectors: bool) -> None:
        self.ctx = ctx
        self.scene = scene
        self.motion_vectors = motion_vectors
        self._vaos: list[tuple[GpuMesh, moderngl.Program, moderngl.VertexArray]] = []
        for mesh in scene.meshes:
            program = programs.program("gbuffer/gbuffer.vert", "gbuffer/gbuffer.frag",
                                       self._defines(mesh))
            vao = ctx.vertex_array(program, [(mesh.positions, "3f", "in_position"),
                                             (mesh.normals, "3f", "in_normal"),
                                             (mesh.uvs, "2f", "in_uv")],
                                   index_buffer=mesh.indices, index_element_size=4,
                                   skip_errors=True)
            self._vaos.append((mesh, program, vao))
        # One framebuffer per set of attachments: the temporal pass swaps G-buffer targets
        # with their previous-frame copies, so two sets alternate.
        self._framebuffers: dict[tuple[int, ...], moderngl.Framebuffer] = {}

    def _defines(self, mesh: GpuMesh) -> dict[str, int]:
        normal_map = mesh.material.normal_map
        return {"MOTION_VECTORS": int(self.motion_vectors),
                **enum_define("NORMAL_MAP", normal_map.kind if normal_map else "none"),
                "ALBEDO_TEXTURE": int(mesh.albedo_texture is not None),
                "EMISSION_TEXTURE": int(mesh.emission_texture is not None),
                "ALPHA_MASK": int(mesh.albedo_texture is not None
                                  and mesh.material.alpha_cutoff is not None)}

    def _framebuffer_for(self, pool: TexturePool) -> moderngl.Framebuffer:
        targets = [pool[name] for name in self._COLOR_TARGETS]
        key = tuple(id(t) for t in targets)
        if key not in self._framebuffers:
            self._framebuffers[key] = self.ctx.framebuffer(color_attachments=targets,
                                                           depth_attachment=pool["depth"])
        return self._framebuffers[key]

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        fbo = self._framebuffer_for(pool)
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.cull_face, self.ctx.front_face = "back", "ccw"
        for mesh, program, vao in self._vaos:
            # a single-sided material's back faces are culled (glTF doubleSided false); mesh
            # transforms never mirror (app/scene.py refuses it), so the winding holds
            if mesh.material.double_sided:
                self.ctx.disable(moderngl.CULL_FACE)
            else:
                self.ctx.enable(moderngl.CULL_FACE)
            set_uniforms(program, self._uniforms(mesh, frame, pool.size), self.compiled_out)
            bind_samplers(program, self._mesh_textures(mesh))
            vao.render(moderngl.TRIANGLES)
        self.ctx.disable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)

    # Uniforms set for every mesh that its permutation may not use.
    compiled_out = {"u_viewport": "MOTION_VECTORS == 0",
                    "u_bump_frequency": "NORMAL_MAP != NORMAL_MAP_BUMPS"}

    def _uniforms(self, mesh: GpuMesh, frame: FrameState, size: tuple[int, int]
                  ) -> dict[str, object]:
        view, previous = frame.view, frame.previous_view or frame.view
        model = mesh.model_at(frame.time)
        material = mesh.material
        values: dict[str, object] = {
            "u_model": gl_matrix(model),
            "u_normal_matrix": gl_matrix(np.linalg.inv(model[:3, :3]).T),
            "u_view": gl_matrix(view.view), "u_view_projection": gl_matrix(view.view_projection),
            "u_camera_position": tuple(view.position), "u_albedo": tuple(material.albedo),
            "u_emission": tuple(mesh.emission_at(frame.time)),
            "u_one_sided_emitter": mesh.one_sided_emitter, "u_mesh_id": float(mesh.mesh_id),
            "u_viewport": size}
        if self.motion_vectors:
            values |= {"u_previous_model": gl_matrix(mesh.model_at(frame.previous_time)),
                       "u_previous_view_projection": gl_matrix(previous.view_projection)}
        if material.normal_map is not None:
            values |= {"u_normal_strength": material.normal_map.strength,
                       "u_bump_frequency": material.normal_map.frequency}
        if self._defines(mesh)["ALPHA_MASK"]:
            values["u_alpha_cutoff"] = material.alpha_cutoff
        return values

    @staticmethod
    def _mesh_textures(mesh: GpuMesh) -> dict[str, moderngl.Texture]:
        """Sampler uniform -> the mesh's own texture (the G-buffer reads no pool texture)."""
        textures = {"u_albedo_texture": mesh.albedo_texture,
                    "u_normal_texture": mesh.normal_texture,
                    "u_emission_texture": mesh.emission_texture}
        return {name: texture for name, texture in textures.items() if texture is not None}

    def sampled(self) -> list[tuple[moderngl.Program, set[str]]]:
        return [(program, set(self._mesh_textures(mesh))) for mesh, program, _ in self._vaos]

    def on_resize(self) -> None:
        self._release_framebuffers()

    def release(self) -> None:
        for _, _, vao in self._vaos:
            vao.release()
        self._release_framebuffers()

    def _release_framebuffers(self) -> None:
        if self._framebuffers:
            # Unbind first: moderngl would otherwise rebind a deleted name when the next
            # framebuffer is created (GL_INVALID_OPERATION).
            self.ctx.detect_framebuffer(0).use()
        for framebuffer in self._framebuffers.values():
            framebuffer.release()
        self._framebuffers.clear()
