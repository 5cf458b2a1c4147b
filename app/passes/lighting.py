"""Stochastic lighting pass (compute): noisy incident light per pixel, encoded as T."""

from __future__ import annotations

import math

import moderngl
import numpy as np

from app.environment import irradiance_bound
from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.passes import gradient
from app.passes.base import (
    FrameState,
    Pass,
    Resource,
    TexturePool,
    groups,
    set_uniforms,
)
from app.passes.signal import (
    SCALAR_FORMAT,
    signal_formats,
    signal_outputs,
    signal_uniforms,
)
from app.ray_offset import ray_offset_floor
from app.scene import Scene
from app.settings import RenderSettings
from app.shared import GUIDED_SAMPLINGS, SSBO_BINDINGS, enum_value
from app.tmath import LUMA


def auto_exposure(scene: Scene) -> float:
    """Pre-exposure that maps the brightest irradiance the scene can deliver to about 1.

    Bounds per source: a sun gives its irradiance, a sky of radiance L at most pi*L (an
    environment: app/environment.py irradiance_bound), an area light of radiance L at most
    pi*L (when it fills the hemisphere). Stored T is then
    of order 1 and a sun of 1e5 does not overflow fp16 (65504).
    """
    bounds = [float(np.dot(LUMA, light.radiance)) * math.pi
              for light in (*scene.quad_lights, *scene.sphere_lights)]
    if scene.sun is not None:
        bounds.append(float(np.dot(LUMA, scene.sun.irradiance)))
    if scene.sky is not None and scene.sky.environment is not None:
        bounds.append(irradiance_bound(scene.sky.environment.radiance))
    elif scene.sky is not None:
        brightest = max(float(np.dot(LUMA, c))
                        for c in (scene.sky.zenith, scene.sky.horizon, scene.sky.ground))
        bounds.append(brightest * math.pi)
    bounds.extend(float(np.dot(LUMA, m.emission)) * math.pi for m in scene.materials)
    peak = max(bounds, default=0.0)
    return 1.0 / peak if peak > 0.0 else 1.0


class SampleBudgetError(RuntimeError):
    """Even one sample per dispatch ends early: the GL implementation's loop budget per
    invocation is too small for a sample of this scene (one line naming the setting)."""


# The shader condition of a sampling that reads no guide.
_UNGUIDED = " and ".join(f"SAMPLING != SAMPLING_{s.upper()}" for s in GUIDED_SAMPLINGS)


class LightingPass(Pass):
    name = "lighting"
    _GBUFFER = {"position": "rgba32f", "normal_geometric": "rg16", "normal_shading": "rg16"}
    # Declared for every scene, used only where the permutation needs them.
    compiled_out = {"u_poison": "POISON == 0",
                    "u_ray_offset_floor": "HEMISPHERE_RAYS == 0 and NUM_AREA_LIGHTS == 0 "
                                     "and HAS_SUN == 0",
                    # rgb projects on it, guided_histogram's uniform share looks at it
                    "gb_normal_shading": "ENCODING != ENCODING_RGB "
                                         "and SAMPLING != SAMPLING_GUIDED_HISTOGRAM",
                    "u_last_chunk": "CHUNKED == 0",
                    "gb_motion": f"GRADIENT_SAMPLES == 0 and {_UNGUIDED}",
                    "history_length_previous": "GRADIENT_SAMPLES == 0",
                    **dict.fromkeys(("guide_surface_history", "u_guide_reset",
                                     "u_guide_distance", "u_guide_samples"),
                                    _UNGUIDED)}
    # Partial sums between the dispatches of one frame's samples (only when there are
    # several): fp32, since a sum of many samples in fp16 would lose the later ones.
    PARTIAL = "lighting_partial"
    # A-SVGF's gradient samples (GRADIENT_SAMPLES; shaders/lighting/lighting.comp).
    GRADIENT_LUMA = gradient.GRADIENT_LUMA
    # --sampling guided and guided_histogram: the guide this frame writes (image
    # out_<key>), and last frame's, <texture>_history, that it reads (sampler
    # <key>_history): sampling -> key -> texture, resource.
    _GUIDE_COMMON = {"guide_surface": ("sampling_guide_surface", Resource(
        "rgba32f", "the guide's surface point and frames (fp32: a world position)")),
        "guide_moment": ("sampling_guide_moment", Resource(
            "r32f", "the running mean of each sample index's square, |y dir|^2 (guided) or "
            "y^2 (guided_histogram): the guide's noise, which its fit takes into account"))}
    GUIDES = {
        "guided": {
            "guide": ("sampling_guide", Resource(
                "rgba32f", "per pixel the running mean of its primary hemisphere samples' "
                "(y dir, y), y = luma(L cos / pdf), and with --sampling-guide all its "
                "next-event samples' too: the next frame's sampling guide")),
            **_GUIDE_COMMON},
        "guided_histogram": {
            **{f"guide_bins{i}": (f"sampling_guide_bins{i}", Resource(
                "rgba16f", f"per pixel the running means of y = luma(L cos / pdf) of its "
                "primary hemisphere samples (and with --sampling-guide all its next-event "
                f"samples) in bins {4 * i}-{4 * i + 3}: the next frame's sampling guide "
                "(halves: a bin's mean of pre-exposed values is a few units)"))
               for i in range(4)},
            **_GUIDE_COMMON},
    }

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, scene: GpuScene,
                 defines: dict[str, int], settings: RenderSettings, exposure: float,
                 target: str = "T_noisy") -> None:
        self.target = target
        self.outputs = signal_outputs(target, settings.encoding, settings.precision,
                                      "this frame's noisy lighting")
        self.gradient_samples = bool(defines.get("GRADIENT_SAMPLES"))
        if self.gradient_samples:
            self.outputs = {**self.outputs, self.GRADIENT_LUMA: Resource(
                gradient.LUMA_FORMAT[settings.precision], gradient.LUMA_REASON)}
        self.guide = next((textures for sampling, textures in self.GUIDES.items()
                           if defines.get("SAMPLING") == enum_value("SAMPLING", sampling)), {})
        if self.guide:
            self.outputs = {**self.outputs, **dict(self.guide.values())}
            self.history = {f"{name}_history": Resource(r.format, f"last frame's {name}")
                            for name, r in self.guide.values()}
            # this frame's guide is next frame's history (begin_frame swaps it in)
            self.carried = frozenset(name for name, _ in self.guide.values())
        self._guide_reset = True
        self.ctx = ctx
        self.scene = scene
        self.spp, self.bounces, self.encoding = settings.spp, settings.bounces, settings.encoding
        self._programs, self._defines = programs, defines
        # The most samples one dispatch takes: all of them until an invocation's loops are
        # seen to end early (llvmpipe's budget), then halved until they are not. A GPU
        # driver has no such budget and keeps one dispatch per frame.
        self.chunk_samples = settings.spp
        self._use_program(chunked=False)
        self.declare_reads({**{f"gb_{name}": name for name in self._GBUFFER},
                            "gb_motion": "motion",
                            "history_length_previous": "history_length_history",
                            **{f"{key}_history": f"{name}_history"
                               for key, (name, _) in self.guide.items()}},
                           {**self._GBUFFER, "motion": "rg16f",
                            "history_length_history": SCALAR_FORMAT[settings.precision]})
        self.counter = ctx.buffer(reserve=4)
        self.truncated = ctx.buffer(reserve=4)
        self.rays_total = 0
        sun = scene.scene.sun
        self._uniforms: dict[str, object] = {
            "u_seed": settings.seed, "u_exposure": exposure, "u_poison": settings.poison,
            "u_ray_offset_floor": ray_offset_floor(scene.extent),
            # Last frame's guide stands for this pixel's when its point is this near: a
            # nearest-pixel reprojection misses by up to a pixel's footprint.
            "u_guide_distance": 1e-2 * scene.extent,
        }
        if sun is not None:
            self._uniforms.update(u_sun_direction=tuple(sun.direction),
                                  u_sun_irradiance=tuple(sun.irradiance),
                                  u_sun_cos_radius=math.cos(math.radians(sun.angular_radius_deg)))
        self._uniforms.update(scene.sky_uniforms())
        self._scene_textures = ({"u_albedo_layers": scene.albedo_layers()}
                                if defines.get("BOUNCE_TEXTURES") or defines.get("ALPHA_MASK")
                                else {})
        if defines.get("HAS_ENVIRONMENT"):
            self._scene_textures = {**self._scene_textures,
                                    "u_environment": scene.environment_texture()}
        self.environment_cdf = (scene.environment_cdf(programs)
                                if defines.get("ENVIRONMENT_NEE") else None)

    @property
    def scene_textures(self) -> dict[str, moderngl.Texture]:  # type: ignore[override]
        """Not pool textures: the BVH (rebuilt where geometry moves, so read at each bind),
        the scene's albedo textures for bounce hits, the environment."""
        bvh = {name: texture for name, texture in self.scene.bvh.items()
               if name != "u_bvh_uvs" or "u_albedo_layers" in self._scene_textures}
        return {**bvh, **self._scene_textures}

    def _use_program(self, chunked: bool) -> None:
        """The program for one dispatch per frame, or for several that sum in fp32."""
        self.shader = self._programs.compute("lighting/lighting.comp",
                                             {**self._defines, "CHUNKED": int(chunked)})
        self.images = signal_uniforms("out", self.target, self.encoding)
        if self._defines.get("GRADIENT_SAMPLES"):
            self.images |= {"out_gradient_luma": self.GRADIENT_LUMA}
        self.images |= {f"out_{key}": name for key, (name, _) in self.guide.items()}
        if chunked:
            self.images |= signal_uniforms("partial", self.PARTIAL, self.encoding)

    def begin_frame(self, pool: TexturePool, reset: bool) -> None:
        # Last frame's guide becomes the history this frame's samples are guided by.
        self._guide_reset = reset
        for name, _ in self.guide.values():
            pool.swap(f"{name}_history", name)

    @property
    def chunks(self) -> int:
        """Dispatches per frame."""
        return -(-self.spp // self.chunk_samples)

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        self.scene.update_bvh(frame.time)
        self.scene.update_lights(frame.time)
        while (truncated := self._dispatch(pool, frame)) > 0:
            if self.chunk_samples == 1:
                raise SampleBudgetError(
                    f"--bounces {self.bounces}: one lighting sample needs more loop "
                    "iterations than this GL implementation allows one shader invocation "
                    f"({truncated} pixels ended early); lower --bounces")
            self.chunk_samples = max(1, self.chunk_samples // 2)  # and the frame again

    def _dispatch(self, pool: TexturePool, frame: FrameState) -> int:
        """The frame's samples in self.chunks dispatches; how many invocations ended their
        sample loop early (then the result is wrong and the frame must be lit again)."""
        chunks = self.chunks
        self._use_program(chunked=chunks > 1)
        if chunks > 1:
            for part, fmt in signal_formats(self.encoding, "fp32").items():
                pool.allocate(f"{self.PARTIAL}.{part}", fmt)  # once per pool (size)
        set_uniforms(self.shader, {**self._uniforms, "u_frame": frame.index,
                                   "u_guide_reset": self._guide_reset,
                                   "u_guide_samples": float(min(self.chunk_samples, self.spp))},
                     self.compiled_out)
        self.bind(pool)
        self.counter.write(np.zeros(1, np.uint32).tobytes())
        self.truncated.write(np.zeros(1, np.uint32).tobytes())
        buffers = {"MATERIALS": self.scene.materials, "LIGHTS": self.scene.lights,
                   "RAY_COUNTER": self.counter, "TRUNCATED": self.truncated}
        if self.environment_cdf is not None:
            buffers["ENVIRONMENT_CDF"] = self.environment_cdf
        for name, buffer in buffers.items():
            buffer.bind_to_storage_buffer(SSBO_BINDINGS[name])
        for chunk in range(chunks):
            begin = chunk * self.chunk_samples
            set_uniforms(self.shader, {
                "u_sample_begin": begin, "u_sample_count": min(self.chunk_samples,
                                                               self.spp - begin),
                "u_last_chunk": chunk == chunks - 1}, self.compiled_out)
            self.shader.run(*groups(pool.size))
            self.ctx.memory_barrier()  # the next chunk reads the partial sums
        # A read back of 4 bytes: it waits for the dispatches, as the frame's end does.
        return int(np.frombuffer(self.truncated.read(), np.uint32)[0])

    def collect_rays(self) -> int:
        """Rays traced in the last frame (read after the GPU finished it)."""
        rays = int(np.frombuffer(self.counter.read(), np.uint32)[0])
        self.rays_total += rays
        return rays

    def release(self) -> None:
        self.counter.release()
        self.truncated.release()
