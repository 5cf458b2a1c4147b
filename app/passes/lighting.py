"""Stochastic lighting pass (compute): noisy incident light per pixel, encoded as T."""

from __future__ import annotations

import math

import moderngl
import numpy as np

from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.passes.base import (
    FrameState,
    Pass,
    TexturePool,
    bind_images,
    bind_samplers,
    groups,
    set_uniforms,
)
from app.passes.signal import signal_outputs, signal_uniforms
from app.scene import Scene
from app.settings import RenderSettings
from app.shared import SSBO_BINDINGS
from app.tmath import LUMA


def auto_exposure(scene: Scene) -> float:
    """Pre-exposure that maps the brightest irradiance the scene can deliver to about 1.

    Bounds per source: a sun gives its irradiance, a sky of radiance L at most pi*L, an
    area light of radiance L at most pi*L (when it fills the hemisphere). Stored T is then
    of order 1 and a sun of 1e5 does not overflow fp16 (65504).
    """
    bounds = [float(np.dot(LUMA, light.radiance)) * math.pi
              for light in (*scene.quad_lights, *scene.sphere_lights)]
    if scene.sun is not None:
        bounds.append(float(np.dot(LUMA, scene.sun.irradiance)))
    if scene.sky is not None:
        brightest = max(float(np.dot(LUMA, c))
                        for c in (scene.sky.zenith, scene.sky.horizon, scene.sky.ground))
        bounds.append(brightest * math.pi)
    bounds.extend(float(np.dot(LUMA, m.emission)) * math.pi for m in scene.materials)
    peak = max(bounds, default=0.0)
    return 1.0 / peak if peak > 0.0 else 1.0


class LightingPass(Pass):
    name = "lighting"
    _GBUFFER = {"position": "rgba32f", "normal_geometric": "rgba16f",
                "normal_shading": "rgba16f"}
    # Declared for every scene, used only where the permutation needs them.
    compiled_out = {"u_poison": "POISON == 0",
                    "u_ray_epsilon": "HEMISPHERE_RAYS == 0 and NUM_AREA_LIGHTS == 0 "
                                     "and HAS_SUN == 0",
                    "gb_normal_shading": "ENCODING != ENCODING_RGB"}  # rgb projects on it

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, scene: GpuScene,
                 defines: dict[str, int], settings: RenderSettings, exposure: float,
                 target: str = "T_noisy") -> None:
        self.target = target
        self.outputs = signal_outputs(target, settings.encoding, settings.precision,
                                      "this frame's noisy lighting")
        self.images = signal_uniforms("out", target, settings.encoding)
        self.ctx = ctx
        self.scene = scene
        self.shader = programs.compute("lighting/lighting.comp", defines)
        self.declare_reads({f"gb_{name}": name for name in self._GBUFFER}, self._GBUFFER)
        self.counter = ctx.buffer(reserve=4)
        self.rays_total = 0
        sun = scene.scene.sun
        self._uniforms: dict[str, object] = {
            "u_seed": settings.seed, "u_exposure": exposure, "u_poison": settings.poison,
            "u_ray_epsilon": 1e-4 * scene.extent,
        }
        if sun is not None:
            self._uniforms.update(u_sun_direction=tuple(sun.direction),
                                  u_sun_irradiance=tuple(sun.irradiance),
                                  u_sun_cos_radius=math.cos(math.radians(sun.angular_radius_deg)))
        self._uniforms.update(scene.sky_uniforms())
        # Not a pool texture: the scene's albedo textures, for bounce hits.
        self._scene_textures = ({"u_albedo_layers": scene.albedo_layers()}
                                if defines.get("BOUNCE_TEXTURES") else {})

    def sampled(self) -> list[tuple[moderngl.ComputeShader, set[str]]]:
        return [(self.shader, set(self.samplers) | set(self._scene_textures))]

    def bind(self, pool: TexturePool) -> None:
        bind_samplers(self.shader, {**{u: pool[t] for u, t in self.samplers.items()},
                                    **self._scene_textures})
        bind_images(self.shader, {u: pool[t] for u, t in self.images.items()})

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        self.scene.update_bvh(frame.time)
        set_uniforms(self.shader, {**self._uniforms, "u_frame": frame.index}, self.compiled_out)
        self.bind(pool)
        self.counter.write(np.zeros(1, np.uint32).tobytes())
        buffers = {"BVH_NODES": self.scene.bvh_nodes, "BVH_TRIANGLES": self.scene.bvh_triangles,
                   "MATERIALS": self.scene.materials, "LIGHTS": self.scene.lights,
                   "RAY_COUNTER": self.counter}
        if self._scene_textures:
            buffers["TRIANGLE_UVS"] = self.scene.bvh_uvs
        for name, buffer in buffers.items():
            buffer.bind_to_storage_buffer(SSBO_BINDINGS[name])
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()

    def collect_rays(self) -> int:
        """Rays traced in the last frame (read after the GPU finished it)."""
        rays = int(np.frombuffer(self.counter.read(), np.uint32)[0])
        self.rays_total += rays
        return rays

    def release(self) -> None:
        self.counter.release()
