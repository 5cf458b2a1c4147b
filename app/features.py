"""What a scene calls for: the effects to simulate, the lighting shader's defines, and why.

Nothing is simulated that the scene does not contain; `tlight render --explain` prints this.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from app.passes.signal import signal_defines
from app.scene import Scene
from app.settings import RenderSettings
from app.shared import (
    GUIDE_RINGS,
    GUIDE_SECTORS,
    GUIDED_SAMPLINGS,
    SAMPLING_DEFENSIVE,
    SAMPLING_UNIFORM_SHARE,
    enum_define,
)


class PlanError(ValueError):
    """Settings that do not go together; one line naming the option."""


@dataclass(frozen=True)
class Effect:
    name: str
    on: bool
    reason: str


@dataclass(frozen=True)
class PassSpec:
    """One pass of the frame: which pass (kind), its name, and where its signals go.

    Signals are named by prefix (textures <name>.v_I and <name>.CoCg); the G-buffer
    targets and the temporal pass's moments have fixed names and are not routed here.
    """

    kind: str                            # the pass: a key of the renderer's constructors
    name: str                            # unique in the frame; GPU timers use it too
    source: str | None = None            # the signal it reads
    target: str | None = None            # the signal it writes
    variance_source: str | None = None   # a-trous: the variance that guides the step
    variance_target: str | None = None   # the variance it writes (variance pass, a-trous)
    history_source: str | None = None    # temporal: what becomes next frame's T_history
    params: dict[str, object] = field(default_factory=dict)  # what the plan decided

    @property
    def reads(self) -> tuple[str, ...]:
        return tuple(x for x in (self.source, self.variance_source) if x is not None)

    @property
    def writes(self) -> tuple[str, ...]:
        return tuple(x for x in (self.target, self.variance_target) if x is not None)

    def describe(self) -> str:
        """One line of --explain: inputs -> outputs, and what the plan decided."""
        reads = ", ".join(self.reads) or _FIXED_INPUTS.get(self.kind, "-")
        writes = ", ".join(self.writes) or _FIXED_OUTPUTS.get(self.kind, "-")
        line = f"{reads} -> {writes}"
        if self.history_source is not None:
            line += f"; next frame's history T_history <- {self.history_source}"
        shown = {k: v for k, v in self.params.items() if k != "defines"}
        if shown:
            line += "  (" + ", ".join(f"{k} {v}" for k, v in shown.items()) + ")"
        return line


# What the passes with fixed inputs and outputs read and write, for --explain.
_FIXED_INPUTS = {"gbuffer": "scene", "lighting": "G-buffer, scene",
                 "gradient": "gradient_luma (lighting), last frame's"}
_FIXED_OUTPUTS = {"gbuffer": "G-buffer", "resolve": "beauty (and irradiance as a running mean)",
                  "gradient": "asvgf_alpha (temporal)"}


@dataclass(frozen=True)
class Plan:
    effects: tuple[Effect, ...]
    lighting_defines: dict[str, int]
    motion_vectors: bool
    stochastic: bool          # any sampled light at all: otherwise there is no noise
    passes: tuple[PassSpec, ...]

    def effect(self, name: str) -> Effect:
        return next(e for e in self.effects if e.name == name)

    @property
    def pass_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.passes)

    def has(self, kind: str) -> bool:
        return any(p.kind == kind for p in self.passes)

    @property
    def signal_source(self) -> str | None:
        """The signal the EXR's T layers hold (None: no stochastic light): the running mean
        where frames are averaged, else the one the resolve projects."""
        accumulated = next((p.target for p in self.passes if p.kind == "accumulate"), None)
        return accumulated or next(p.source for p in self.passes if p.kind == "resolve")

    @property
    def history_source(self) -> str | None:
        """The signal that becomes next frame's history (None: no temporal pass)."""
        return next((p.history_source for p in self.passes if p.kind == "temporal"), None)


# --explain's line for the primary hit's hemisphere strategy (ALGORITHM.md section 6).
_SAMPLING_REASONS = {
    "cosine": "cosine around Ng at the primary hit (pdf cos/pi), the default: on the 8 "
              "shipped scenes guided measured 0.94-1.25x cosine's single-frame accuracy at "
              "equal samples but 0.81-1.12x at equal time (below 0.95x on 3), its guide with "
              "next-event estimation 0.78-1.17x, uniform 0.63-1.57x (better on Normalmap "
              "alone), guided_histogram 0.90-1.74x at equal samples but 0.55-1.28x at equal "
              "time (ALGORITHM.md section 6)",
    "uniform": "uniform around Ng at the primary hit (pdf 1/(2 pi)): Y's samples do not "
               "blow up at grazing angles",
    "guided": "a vMF lobe fitted to the last frames' {guide} (kappa from "
              f"|v|/Y) + at least {SAMPLING_DEFENSIVE:.0%} cosine, divided by the mixture's "
              "full pdf; cosine where there is no history (first frame, disocclusion)",
    "guided_histogram": f"a {GUIDE_RINGS} x {GUIDE_SECTORS} histogram of the last frames' "
                        "{guide} over bins of equal cosine measure, at least "
                        f"{SAMPLING_DEFENSIVE:.0%} cosine, and {SAMPLING_UNIFORM_SHARE:.0%} "
                        "uniform where the shading normal leans from Ng (bounded weights), "
                        "divided by the full pdf; the bins even where there is no history "
                        "(first frame, disocclusion)",
}
# What --sampling-guide fits guided's lobe to, in that line.
_GUIDE_SOURCES = {"hemisphere": "hemisphere samples (next-event estimation's left out)",
                  "all": "samples, next-event estimation's too (--sampling-guide all)"}


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def plan_frame(scene: Scene, settings: RenderSettings, accumulate: bool = False,
               interactive: bool = False, jitter: bool | None = None) -> Plan:
    """jitter: the G-buffer moves within the pixel per frame (default: default_jitter); the
    resolve then averages each frame's own projection."""
    n_quads, n_spheres = len(scene.quad_lights), len(scene.sphere_lights)
    emissive = scene.has_emissive_meshes
    sky = scene.sky is not None
    environment = sky and scene.sky.environment is not None
    sun = scene.sun is not None
    bounces = settings.bounces
    hemisphere = sky or emissive or bounces > 0
    # Indirect light needs something to bounce.
    direct_sources = n_quads + n_spheres > 0 or sun or sky or emissive
    bounce_textures = scene.has_albedo_textures and bounces > 0 and direct_sources
    alpha_masks = scene.has_alpha_masks and direct_sources
    effects = (
        Effect("area lights", n_quads + n_spheres > 0,
               f"{_count(n_quads, 'quad light')}, {_count(n_spheres, 'sphere light')}: "
               "next-event estimation with shadow rays" if n_quads + n_spheres
               else "no [[lights]]: light sampling not compiled"),
        Effect("sun", sun, "[sun] present: cone sampling with shadow rays" if sun
               else "no [sun] table: sun code not compiled"),
        Effect("sky", sky, _sky_reason(scene, settings) if sky
               else "no [sky] table: no sky rays"),
        Effect("emissive meshes", emissive, "a mesh material has emission: hemisphere rays "
               "gather it" if emissive else "no mesh material emits"),
        Effect("indirect bounces", bounces > 0 and direct_sources,
               f"bounces = {bounces}: closest hit + next-event estimation at each hit"
               if bounces > 0 else "bounces = 0: no indirect tracing"),
        Effect("bounce textures", bounce_textures,
               "a material has an albedo texture: bounce hits read it at their UV "
               "(normal maps are not applied there)"
               if bounce_textures else "no albedo texture" if not scene.has_albedo_textures
               else "no bounce hits to read albedo textures at"),
        Effect("alpha masks", alpha_masks,
               "a material is alpha-masked (glTF alphaMode MASK): the G-buffer discards its "
               "holes and rays pass through them" if alpha_masks
               else "no alpha-masked material" if not scene.has_alpha_masks
               else "no rays to pass through its holes (the G-buffer still discards them)"),
        Effect("hemisphere sampling", hemisphere and direct_sources,
               _SAMPLING_REASONS[settings.sampling].format(
                   guide=_GUIDE_SOURCES[settings.sampling_guide]) if hemisphere and direct_sources
               else f"no hemisphere rays: --sampling {settings.sampling} has nothing to do"),
        Effect("normal maps", scene.has_normal_maps, "a material has a normal map: detail "
               "normals in the G-buffer" if scene.has_normal_maps else "no normal maps"),
        Effect("motion vectors", scene.animated or interactive,
               "camera, mesh or light keyframes: reprojection needs them" if scene.animated
               else "interactive camera (viewer): reprojection needs them" if interactive
               else "nothing moves: no motion-vector work"),
    )
    stochastic = direct_sources
    gradients = asvgf_gradients(settings, accumulate) and direct_sources
    # the primary hit's hemisphere strategy; without hemisphere rays there is none
    sampling = settings.sampling if hemisphere and direct_sources else "cosine"
    lighting_defines = {
        "NUM_QUAD_LIGHTS": n_quads,
        "NUM_AREA_LIGHTS": n_quads + n_spheres,
        "HAS_SUN": int(sun),
        "HAS_SKY": int(sky),
        "HAS_ENVIRONMENT": int(environment),
        "ENVIRONMENT_NEE": int(environment and settings.environment_sampling == "mis"),
        "HAS_EMISSIVE_MESHES": int(emissive),
        "BOUNCES": bounces if direct_sources else 0,
        "BOUNCE_TEXTURES": int(bounce_textures),
        "ALPHA_MASK": int(alpha_masks),
        "HEMISPHERE_RAYS": int(hemisphere and direct_sources),
        "SPP": settings.spp,
        **enum_define("SAMPLING", sampling),
        # --sampling-guide all: the guide holds next-event estimation's samples too
        "GUIDE_NEE": int(sampling in GUIDED_SAMPLINGS and settings.sampling_guide == "all"),
        # the gradient samples' luma is the temporal pass's (signal_luma): it projects
        **signal_defines(settings.encoding, settings.precision, chroma=settings.chroma,
                         projection=settings.projection if gradients else None,
                         sh_irradiance=settings.sh_irradiance),
        "POISON": int(settings.poison > 0.0),
        # A-SVGF's re-shaded gradient samples: only where the temporal pass uses them
        "GRADIENT_SAMPLES": int(gradients),
    }
    if settings.variance == "t" and settings.encoding == "rgb":
        raise PlanError("--variance t: needs --encoding t or sh (rgb has no direction)")
    if jitter and accumulate and not per_frame_resolve(settings.encoding):
        raise PlanError(f"--encoding {settings.encoding}: pixel-area sampling (jitter) needs "
                        "--encoding rgb (a mean T over two surfaces is not one surface's T)")
    return Plan(effects, lighting_defines, scene.animated or interactive, stochastic,
                _passes(settings, stochastic, accumulate, scene.animated or interactive,
                        default_jitter(settings, accumulate) if jitter is None else jitter,
                        lighting_defines))


def _sky_reason(scene: Scene, settings: RenderSettings) -> str:
    sky = scene.sky
    assert sky is not None
    if sky.environment is None:
        return f"[sky] {sky.kind}: cosine rays with visibility"
    image = f"[sky] environment {sky.environment.image.name}"
    if settings.environment_sampling == "hemisphere":
        return f"{image}: cosine rays with visibility alone (environment_sampling hemisphere)"
    return (f"{image}: importance-sampled (luma x sin theta CDF) with shadow rays, MIS "
            "(power heuristic) with the cosine rays")


def _passes(settings: RenderSettings, stochastic: bool, accumulate: bool,
            motion_vectors: bool, jitter: bool, lighting_defines: dict[str, int]
            ) -> tuple[PassSpec, ...]:
    """The frame in order, each pass with the signal it reads and writes."""
    passes = [PassSpec("gbuffer", "gbuffer", params={"motion_vectors": motion_vectors})]
    signal, precision = None, settings.precision
    if stochastic:
        passes.append(PassSpec("lighting", "lighting", target="T_noisy",
                               params={"defines": lighting_defines}))
        signal = "T_noisy"
        if accumulate:
            # A mean over thousands of frames needs fp32: fp16's 11-bit mantissa stalls 1/n.
            # It is what the EXR's T layers keep. With a jittered G-buffer (rgb only) the
            # resolve averages each frame's own result instead (the mean projected on one
            # frame's normal and albedo would be wrong where they change within the pixel).
            passes.append(PassSpec("accumulate", "accumulate", source=signal, target="T_mean"))
            if not jitter:
                signal, precision = "T_mean", "fp32"
        elif settings.denoise == "svgf":
            passes += _svgf(settings)
            signal = passes[-1].target if passes[-1].kind == "atrous" else "T_temporal"
    passes.append(PassSpec("resolve", "resolve", source=signal,
                           params={"source_precision": precision,
                                   "running_mean": accumulate and jitter}))
    return tuple(passes)


def asvgf_gradients(settings: RenderSettings, accumulate: bool) -> bool:
    """Whether the frame has A-SVGF's gradient pass: --temporal asvgf on the denoised path."""
    return settings.temporal == "asvgf" and settings.denoise == "svgf" and not accumulate


def default_jitter(settings: RenderSettings, accumulate: bool) -> bool:
    """Pixel-area sampling (a jittered G-buffer) by default only in --accumulate of rgb,
    whose box-filtered mean is exact. T holds one surface's light: where a pixel's area
    covers two surfaces (silhouettes), a mean T mixes light from two hemispheres, which no
    projection undoes (the Cornell box's small box came out 14% dark, all at its edges), so
    t and sh keep pixel centres, where their converged image is exact."""
    return accumulate and per_frame_resolve(settings.encoding)


def per_frame_resolve(encoding: str) -> bool:
    """Whether averaging each frame's projected signal gives the projection of the mean:
    only where the projection is linear in the signal (rgb holds irradiance already). The
    t and sh projections are not (a mean of few-sample projections is not the projection
    of the converged T: under a uniform sky the document's is 0.84 pi L at 8 samples a
    frame against 2 pi L converged)."""
    return encoding == "rgb"


def _svgf(settings: RenderSettings) -> list[PassSpec]:
    """Temporal accumulation, the variance estimate and the a-trous steps, ping-ponging
    between two targets. SVGF feeds its first a-trous output back as next frame's history
    (--feedback atrous); it is written to its own target, T_feedback, so that the
    ping-pong does not overwrite it. Without a-trous steps, or with --feedback temporal,
    the temporal output is the history."""
    iterations = settings.atrous_iterations
    from_first = settings.feedback == "atrous" and iterations > 0
    # A-SVGF: the temporal gradients (from the lighting pass's re-shaded samples) give the
    # temporal pass its per-pixel blend floor.
    gradient = ([PassSpec("gradient", "gradient", params={"strata": "3x3"})]
                if settings.temporal == "asvgf" else [])
    steps = [*gradient,
             PassSpec("temporal", "temporal", source="T_noisy", target="T_temporal",
                      history_source="T_feedback" if from_first else "T_temporal"),
             PassSpec("variance", "variance", source="T_temporal", variance_target="variance")]
    for i in range(iterations):
        previous = steps[-1]
        steps.append(PassSpec(
            "atrous", f"atrous[{i}]",
            source=previous.target or previous.source,
            target="T_feedback" if (i == 0 and from_first) else f"T_atrous{i % 2}",
            variance_source=previous.variance_target, variance_target=f"variance_atrous{i % 2}",
            params={"iteration": i}))
    return steps


def explain(scene: Scene, plan: Plan) -> str:
    lines = [f"scene {scene.path.name}: {scene.triangle_count} triangles"]
    width = max(len(e.name) for e in plan.effects)
    for effect in plan.effects:
        lines.append(f"  {effect.name:<{width}}  {'on ' if effect.on else 'off'}  {effect.reason}")
    if not plan.stochastic:
        lines.append("  no stochastic light: lighting pass skipped, nothing to denoise")
    elif not plan.has("temporal"):
        lines.append("  denoiser off (--denoise none or --accumulate)")
    defines = " ".join(f"{k}={v}" for k, v in plan.lighting_defines.items())
    lines.append(f"lighting defines: {defines}")
    lines.append(f"passes: {' -> '.join(plan.pass_names)}")
    width = max(len(name) for name in plan.pass_names)
    for spec in plan.passes:
        lines.append(f"  {spec.name:<{width}}  {spec.describe()}")
    return "\n".join(lines)
