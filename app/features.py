"""What a scene calls for: the effects to simulate, the lighting shader's defines, and why.

Nothing is simulated that the scene does not contain; `tlight render --explain` prints this.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.passes.signal import signal_defines
from app.scene import Scene
from app.settings import RenderSettings


class PlanError(ValueError):
    """Settings that do not go together; one line naming the option."""


@dataclass(frozen=True)
class Effect:
    name: str
    on: bool
    reason: str


@dataclass(frozen=True)
class Plan:
    effects: tuple[Effect, ...]
    lighting_defines: dict[str, int]
    motion_vectors: bool
    stochastic: bool          # any sampled light at all: otherwise there is no noise
    passes: tuple[str, ...]

    def effect(self, name: str) -> Effect:
        return next(e for e in self.effects if e.name == name)


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def plan_frame(scene: Scene, settings: RenderSettings, accumulate: bool = False,
               interactive: bool = False) -> Plan:
    n_quads, n_spheres = len(scene.quad_lights), len(scene.sphere_lights)
    emissive = scene.has_emissive_meshes
    sky = scene.sky is not None
    sun = scene.sun is not None
    bounces = settings.bounces
    hemisphere = sky or emissive or bounces > 0
    # Indirect light needs something to bounce.
    direct_sources = n_quads + n_spheres > 0 or sun or sky or emissive
    effects = (
        Effect("area lights", n_quads + n_spheres > 0,
               f"{_count(n_quads, 'quad light')}, {_count(n_spheres, 'sphere light')}: "
               "next-event estimation with shadow rays" if n_quads + n_spheres
               else "no [[lights]]: light sampling not compiled"),
        Effect("sun", sun, "[sun] present: cone sampling with shadow rays" if sun
               else "no [sun] table: sun code not compiled"),
        Effect("sky", sky, f"[sky] {scene.sky.kind}: cosine rays with visibility" if sky
               else "no [sky] table: no sky rays"),
        Effect("emissive meshes", emissive, "a mesh material has emission: hemisphere rays "
               "gather it" if emissive else "no mesh material emits"),
        Effect("indirect bounces", bounces > 0 and direct_sources,
               f"bounces = {bounces}: closest hit + next-event estimation at each hit"
               if bounces > 0 else "bounces = 0: no indirect tracing"),
        Effect("normal maps", scene.has_normal_maps, "a material has a normal map: detail "
               "normals in the G-buffer" if scene.has_normal_maps else "no normal maps"),
        Effect("motion vectors", scene.animated or interactive,
               "camera or mesh keyframes: reprojection needs them" if scene.animated
               else "interactive camera (viewer): reprojection needs them" if interactive
               else "nothing moves: no motion-vector work"),
    )
    stochastic = direct_sources
    lighting_defines = {
        "NUM_QUAD_LIGHTS": n_quads,
        "NUM_AREA_LIGHTS": n_quads + n_spheres,
        "HAS_SUN": int(sun),
        "HAS_SKY": int(sky),
        "HAS_EMISSIVE_MESHES": int(emissive),
        "BOUNCES": bounces if direct_sources else 0,
        "HEMISPHERE_RAYS": int(hemisphere and direct_sources),
        "SPP": settings.spp,
        **signal_defines(settings.encoding, settings.precision),
        "POISON": int(settings.poison > 0.0),
    }
    if settings.variance == "t" and settings.encoding == "rgb":
        raise PlanError("--variance t: needs --encoding t or sh (rgb has no direction)")
    passes = ["gbuffer"]
    if stochastic:
        passes.append("lighting")
        if accumulate:
            passes.append("accumulate")
        elif settings.denoise == "svgf":
            passes += ["temporal", "variance",
                       *(f"atrous[{i}]" for i in range(settings.atrous_iterations))]
    passes.append("resolve")
    return Plan(effects, lighting_defines, scene.animated or interactive, stochastic,
                tuple(passes))


def explain(scene: Scene, plan: Plan) -> str:
    lines = [f"scene {scene.path.name}: {scene.triangle_count} triangles"]
    width = max(len(e.name) for e in plan.effects)
    for effect in plan.effects:
        lines.append(f"  {effect.name:<{width}}  {'on ' if effect.on else 'off'}  {effect.reason}")
    if not plan.stochastic:
        lines.append("  no stochastic light: lighting pass skipped, nothing to denoise")
    elif "temporal" not in plan.passes:
        lines.append("  denoiser off (--denoise none or --accumulate)")
    defines = " ".join(f"{k}={v}" for k, v in plan.lighting_defines.items())
    lines.append(f"lighting defines: {defines}")
    lines.append(f"passes: {' -> '.join(plan.passes)}")
    return "\n".join(lines)
