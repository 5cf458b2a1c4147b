#version 430
// Stochastic lighting pass: per pixel and frame, samples incident light and encodes each
// sample with encode_sample (irradiance_to_T(L / pdf, dir) for T), summed with accumulate_T
// (ALGORITHM.md section 2, step 1). Effects compile in only when the scene has them:
// NUM_AREA_LIGHTS (NUM_QUAD_LIGHTS of them quads), HAS_SUN, HAS_SKY, BOUNCES,
// HAS_EMISSIVE_MESHES; HEMISPHERE_RAYS is on when any of the last three needs rays;
// HAS_ENVIRONMENT: the sky is an image, ENVIRONMENT_NEE: sampled by importance at every
// vertex and combined with the hemisphere rays by MIS (docs/environment.md);
// BOUNCE_TEXTURES where bounce hits read albedo textures; ALPHA_MASK where rays pass through
// alpha-masked holes (glTF alphaMode MASK). GRADIENT_SAMPLES (A-SVGF,
// app/passes/gradient.py): every pixel also writes the luma of its samples, and one pixel
// per GRADIENT_STRATUM^2 stratum takes its samples with the random numbers that the pixel
// it reprojects to used last frame (its samples this frame are the re-shade). SAMPLING
// (include/primary_sampling.glsl): the primary hit's hemisphere strategy; guided and
// guided_histogram read their guide from last frame (ALGORITHM.md section 6).
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;

#include "include/t_storage.glsl"
#include "include/signal.glsl"
#include "include/octahedral.glsl"
#include "include/rng.glsl"
#include "include/primary_sampling.glsl"
#if ALPHA_MASK
#define BVH_ALPHA_MASK
#endif
#include "include/bvh.glsl"
#include "include/ray_offset.glsl"
#if NUM_AREA_LIGHTS > 0
#include "include/lights.glsl"
#endif
#if HAS_SKY
#include "include/sky.glsl"
#endif
#if ENVIRONMENT_NEE
#include "include/environment_sampling.glsl"
#endif

uniform sampler2D gb_position;  // units set by name (app/passes/base.py bind)
uniform sampler2D gb_normal_geometric;
uniform sampler2D gb_normal_shading;  // rgb projects samples on it
#if GRADIENT_SAMPLES || SAMPLING_IS_GUIDED
uniform sampler2D gb_motion;
#endif
#if SAMPLING_IS_GUIDED
// The guide (app/passes/lighting.py): per pixel, a running mean over at most
// SAMPLING_GUIDE_FRAMES frames of its primary hemisphere samples' y = luma(L cos / pdf)
// (next-event estimation's left out unless GUIDE_NEE: its lights are sampled already) and
// where it was taken; guided keeps (y dir, y) and each sample index's |y dir|^2,
// guided_histogram y per bin (the mat4 of include/primary_sampling.glsl) and each sample
// index's y^2. Last frame's, reprojected, guides this frame's samples.
uniform sampler2D guide_moment_history;   // the mean |y dir|^2, or y^2
layout(r32f) writeonly uniform image2D out_guide_moment;
#if SAMPLING == SAMPLING_GUIDED
uniform sampler2D guide_history;          // (v, Y) of the mean, pre-exposed
layout(rgba32f) writeonly uniform image2D out_guide;
#else
uniform sampler2D guide_bins0_history;  // bins 0-3, pre-exposed; guide_bins1 4-7, ...
uniform sampler2D guide_bins1_history;
uniform sampler2D guide_bins2_history;
uniform sampler2D guide_bins3_history;
layout(rgba16f) writeonly uniform image2D out_guide_bins0;
layout(rgba16f) writeonly uniform image2D out_guide_bins1;
layout(rgba16f) writeonly uniform image2D out_guide_bins2;
layout(rgba16f) writeonly uniform image2D out_guide_bins3;
#endif
uniform sampler2D guide_surface_history;  // (position, frames in the mean; 0: none)
layout(rgba32f) writeonly uniform image2D out_guide_surface;
uniform bool u_guide_reset;      // first frame or camera cut: there is no last frame
uniform float u_guide_distance;  // how far last frame's point may be from this one's
uniform float u_guide_samples;   // the samples a frame adds to it: the first dispatch's
#endif
#if GRADIENT_SAMPLES
// The luma of this frame's samples (the first dispatch's, per sample), signed where they
// used another pixel's random numbers (the gradient pixel): include/gradient_luma.glsl.
#include "include/gradient_luma.glsl"
layout(GRADIENT_LUMA_FORMAT) writeonly uniform image2D out_gradient_luma;
uniform sampler2D history_length_previous;  // the temporal pass's, last frame's
#endif
layout(T_VI_FORMAT) writeonly uniform image2D out_v_I;
#if SIGNAL_HAS_COCG
layout(T_COCG_FORMAT) writeonly uniform image2D out_CoCg;
#endif

// albedo.w: MATERIAL_KIND (app/shared.py); area lights have rows of their own, kind light.
// emission.w: the layer of the material's albedo texture in u_albedo_layers, or -1.
struct Material { vec4 albedo; vec4 emission; };
bool is_light(Material material) { return int(material.albedo.w) == MATERIAL_KIND_LIGHT; }

#if BOUNCE_TEXTURES || ALPHA_MASK
#include "include/color.glsl"
// Every albedo texture at one size (app/gpu_scene.py albedo_layers), and per BVH slot its
// triangle's UVs and alpha cutoff: (uv0, uv1), (uv2, cutoff, 0).
uniform sampler2DArray u_albedo_layers;
// Two texels per slot, a texture as the BVH's (include/bvh.glsl: why not a buffer).
uniform usampler2D u_bvh_uvs;

vec4 triangle_uvs(int slot, int part) {
    return uintBitsToFloat(bvh_texel(u_bvh_uvs, 2 * slot + part));
}

vec2 triangle_uv(Hit hit) {
    vec4 a = triangle_uvs(hit.triangle, 0), b = triangle_uvs(hit.triangle, 1);
    vec2 w = hit.barycentric;  // weights of v1 and v2 (Möller–Trumbore's u, v)
    return a.xy * (1.0 - w.x - w.y) + a.zw * w.x + b.xy * w.y;
}
#endif

// The albedo a bounce hit reflects with: the material's, times its albedo texture at the
// hit's UV, decoded from sRGB as the G-buffer does. Level 0 at one point: the pixel's many
// bounce rays average it. Normal maps are not applied at bounce vertices (the geometric
// normal shades them).
vec3 hit_albedo(Material material, Hit hit) {
#if BOUNCE_TEXTURES
    if (material.emission.w >= 0.0) {
        vec3 texel = textureLod(u_albedo_layers, vec3(triangle_uv(hit), material.emission.w),
                                0.0).rgb;
        return material.albedo.rgb * srgb_to_linear(texel);
    }
#endif
    return material.albedo.rgb;
}
layout(std430, binding = MATERIALS_BINDING) readonly buffer Materials { Material materials[]; };

#if ALPHA_MASK
// A hit in a hole: the albedo texture's alpha below the triangle's cutoff (0: opaque).
bool bvh_alpha_cut(int slot, vec2 barycentric) {
    float cutoff = triangle_uvs(slot, 1).z;
    if (cutoff <= 0.0) return false;
    float layer = materials[triangle_material(slot)].emission.w;
    vec2 uv = triangle_uv(Hit(0.0, slot, barycentric));
    return textureLod(u_albedo_layers, vec3(uv, layer), 0.0).a < cutoff;
}
#endif
layout(std430, binding = RAY_COUNTER_BINDING) buffer RayCounter { uint rays_traced; };
// Invocations whose sample loop ended before its count (app/passes/lighting.py reads it).
layout(std430, binding = TRUNCATED_BINDING) buffer Truncated { uint truncated_invocations; };

uniform uint u_frame;
// This dispatch's samples of the pixel's SPP: [u_sample_begin, u_sample_begin + count).
// The pass splits SPP over dispatches where one invocation cannot take them all (llvmpipe
// ends every loop of an invocation once their iterations together reach about 65535).
uniform uint u_sample_begin;
uniform int u_sample_count;
#if CHUNKED
// Partial sums of the chunks so far, fp32; the last chunk stores the signal.
layout(rgba32f) uniform image2D partial_v_I;
#if SIGNAL_HAS_COCG
layout(rg32f) uniform image2D partial_CoCg;
#endif
uniform bool u_last_chunk;
#endif
uniform uint u_seed;
uniform float u_exposure;       // pre-exposure: keeps stored fp16 values near 1
uniform float u_ray_offset_floor;  // offset_ray_origin's near 0 (include/ray_offset.glsl)
#if HAS_SUN
uniform vec3 u_sun_direction;   // toward the sun
uniform vec3 u_sun_irradiance;
uniform float u_sun_cos_radius;
#endif

const float RAY_FAR = 1e30;
uint ray_count = 0u;

bool occluded(vec3 origin, vec3 dir, float dist) {
    ++ray_count;
    return trace_any(origin, dir, dist);
}

// Next-event estimation: one sample per light kind, each with its direction and L / pdf.
#if NUM_AREA_LIGHTS > 0
// The shadow ray stops just short of the sampled point, so the light's own triangles do not
// shadow it; other lights do. A sphere is sampled on its analytic surface, and its icosphere
// in the BVH lies inside that surface, so it is entered no nearer than the sampled point.
bool area_light_sample(vec3 origin, vec3 ng, inout Rng rng, out vec3 dir, out vec3 value) {
    vec3 u = vec3(rng_next(rng), rng_next(rng), rng_next(rng));
    float dist;
    if (!sample_area_light(origin, u, dir, dist, value) || dot(dir, ng) <= 0.0) return false;
    return !occluded(origin, dir, dist * (1.0 - 1e-4));
}
#endif

#if HAS_SUN
bool sun_sample(vec3 origin, vec3 ng, inout Rng rng, out vec3 dir, out vec3 value) {
    dir = sample_cone(u_sun_direction, u_sun_cos_radius, vec2(rng_next(rng), rng_next(rng)));
    value = u_sun_irradiance;  // radiance / pdf of a uniform cone = its irradiance
    return dot(dir, ng) > 0.0 && !occluded(origin, dir, RAY_FAR);
}
#endif

#if ENVIRONMENT_NEE
// MIS by the power heuristic (Veach 1997, beta = 2): the weight of a sample drawn with pdf a
// where the other strategy would have drawn it with pdf b (the two weights sum to 1).
float mis_weight(float a, float b) {
    float a2 = a * a, sum = a2 + b * b;
    return sum > 0.0 ? a2 / sum : 0.0;
}

// The environment as a light: a direction by its CDFs, its pdf and radiance; false below
// n's horizon, where the environment is black, or where the scene occludes it.
bool environment_sample(vec3 origin, vec3 n, inout Rng rng, out vec3 dir, out vec3 radiance,
                        out float pdf) {
    if (!sample_environment(vec2(rng_next(rng), rng_next(rng)), dir, pdf)
        || dot(dir, n) <= 0.0) {
        return false;
    }
    radiance = environment_radiance(dir);
    return !occluded(origin, dir, RAY_FAR);
}
#endif

#if HEMISPHERE_RAYS
// Irradiance at a path vertex from next-event estimation (lights, sun and environment); the
// bounce ray leaving it is cosine-sampled, which the environment's MIS weight counts on.
vec3 direct_irradiance(vec3 origin, vec3 n, inout Rng rng) {
    vec3 irradiance = vec3(0.0);
    vec3 dir, value;
#if NUM_AREA_LIGHTS > 0
    if (area_light_sample(origin, n, rng, dir, value)) irradiance += value * dot(dir, n);
#endif
#if HAS_SUN
    if (sun_sample(origin, n, rng, dir, value)) irradiance += value * dot(dir, n);
#endif
#if ENVIRONMENT_NEE
    float pdf;
    if (environment_sample(origin, n, rng, dir, value, pdf)) {
        float cos_theta = dot(dir, n);
        irradiance += value * (mis_weight(pdf, cos_theta * (1.0 / PI)) / pdf) * cos_theta;
    }
#endif
    return irradiance;
}

// Radiance arriving along a ray: sky on a miss, mesh emission on a hit, and up to BOUNCES
// diffuse bounces with next-event estimation at each. dir_pdf: the pdf dir was drawn with at
// the vertex it leaves (and each bounce's after it), for the environment's MIS weight.
// Area lights are geometry in the BVH (GpuScene.world_triangles): a ray that hits one stops
// there, and adds nothing. Their emission is counted by next-event estimation alone, at the
// vertex the ray left from (the pixel, or the previous bounce); adding it here too would
// count it twice. So the path ends there, and the light's body shadows what lies behind it.
vec3 incident_radiance(vec3 origin, vec3 dir, float dir_pdf, inout Rng rng) {
    vec3 radiance = vec3(0.0);
    vec3 throughput = vec3(1.0);
    for (int bounce = 0; ; ++bounce) {
        Hit hit;
        ++ray_count;
        if (!trace_closest(origin, dir, RAY_FAR, hit)) {
#if ENVIRONMENT_NEE
            // the vertex sampled the environment too: this ray is one of two strategies
            radiance += throughput * sky_radiance(dir) * mis_weight(dir_pdf, environment_pdf(dir));
#elif HAS_SKY
            radiance += throughput * sky_radiance(dir);
#endif
            break;
        }
        Material material = materials[triangle_material(hit.triangle)];
        if (is_light(material)) break;  // counted by next-event estimation: see above
#if HAS_EMISSIVE_MESHES
        radiance += throughput * material.emission.rgb;
#endif
        if (bounce >= BOUNCES) break;
        vec3 n = triangle_normal(hit.triangle);
        n = dot(n, dir) < 0.0 ? n : -n;
        // the hit from its barycentrics: on the triangle's plane to a few ulps, where
        // origin + t dir is off it by t's own error too
        origin = offset_ray_origin(hit_position(hit), n, u_ray_offset_floor);
        throughput *= hit_albedo(material, hit);  // Lambert, cosine-sampled: f cos / pdf = albedo
        radiance += throughput * direct_irradiance(origin, n, rng) * (1.0 / PI);
        dir = sample_cosine(n, vec2(rng_next(rng), rng_next(rng)));
        dir_pdf = max(dot(dir, n), 0.0) * (1.0 / PI);
    }
    return radiance;
}
#endif

vec3 shading_normal, geometric_normal;
#if POISON
// Debug (--poison): replace this fraction of samples by NaN, +Inf or -Inf, drawn from a hash
// of its own so that the clean samples stay exactly those of an unpoisoned run.
uniform float u_poison;
uint poison_counter = 0u;
vec3 poisoned(vec3 value, uvec2 pixel) {
    uint h = pcg_hash(pixel.x ^ pcg_hash(pixel.y ^ pcg_hash(u_frame ^ pcg_hash(0x5eedu
                      + poison_counter++))));
    if (float(h >> 8) * (1.0 / 16777216.0) >= u_poison) return value;
    float zero = 0.0;  // a runtime zero, so the compiler cannot fold these away
    return vec3(h % 3u == 0u ? zero / zero : (h % 3u == 1u ? 1.0 / zero : -1.0 / zero));
}
#endif

// A sample that is not finite (a NaN or Inf from anywhere upstream) is dropped here, at
// its source, rather than spoiling the pixel's other samples.
void add_sample(inout T accum, vec3 value, vec3 dir) {
#if POISON
    value = poisoned(value, uvec2(gl_GlobalInvocationID.xy));
#endif
    T encoded = encode_sample(value * u_exposure, dir, shading_normal, geometric_normal);
    if (finite_T(encoded)) accumulate_T(accum, encoded, 1.0 / float(SPP));
}

// The pixel's random stream for this dispatch: the first one's is the stream of a single
// dispatch (so splitting SPP does not change images whose SPP fits one), later ones mix in
// their first sample's index.
Rng chunk_rng(ivec2 pixel) {
    Rng rng = rng_init(uvec2(pixel), u_frame, u_seed);
    if (u_sample_begin > 0u) rng.state = pcg_hash(rng.state ^ pcg_hash(u_sample_begin));
    return rng;
}

#if CHUNKED
T load_partial(ivec2 pixel) {
#if SIGNAL_HAS_COCG
    return T(imageLoad(partial_v_I, pixel), imageLoad(partial_CoCg, pixel).xy);
#else
    return T(imageLoad(partial_v_I, pixel), vec2(0.0));
#endif
}

void store_partial(ivec2 pixel, T accum) {
    imageStore(partial_v_I, pixel, accum.v_I);
#if SIGNAL_HAS_COCG
    imageStore(partial_CoCg, pixel, vec4(accum.CoCg, 0.0, 0.0));
#endif
}
#endif

// A sample's share of the guide, y = luma(L cos / pdf), the irradiance's integrand, bounded
// (at most pi L / (1 - lobe), or pi L / SAMPLING_DEFENSIVE) where T's L / pdf is not
// (ALGORITHM.md 6): guided's (y dir, y) in column 0, guided_histogram's y in dir's bin.
void guide_add(inout mat4 share, vec3 value, vec3 dir, vec3 ng) {
    float y = dot(LUMA_WEIGHTS, value) * dot(dir, ng) * u_exposure;
    if (isnan(y) || isinf(y)) return;
#if SAMPLING == SAMPLING_GUIDED_HISTOGRAM
    int b = guide_bin(dir, ng);
    share[b / 4][b % 4] += y;
#else
    share[0] += vec4(dir * y, y);
#endif
}

// This dispatch's u_sample_count samples at `origin`, added to accum, and the guide's share
// of each sample index (guide_add) summed in `hemisphere`, its square (guided: |y dir|^2,
// guided_histogram: y^2) in `squares` (the guide's input); false when the loop budget ended
// the loop early.
bool shade(inout T accum, vec3 origin, vec3 ng, Rng rng, Guide guide, inout mat4 hemisphere,
           inout float squares) {
        // One iteration more than the samples, which only notes that the loop got there:
        // a loop budget spent during any sample's tracing ends this loop before it.
        bool completed = false;
        for (int s = 0; s <= u_sample_count; ++s) {
            if (s == u_sample_count) {
                completed = true;
                break;
            }
            vec3 dir, value;
            // This sample index's share of the guide, (y dir, y): its hemisphere ray's, and
            // with GUIDE_NEE (--sampling-guide all) its next-event estimation's too, so that
            // the guide follows last frame's whole T (ALGORITHM.md section 6).
            mat4 share = mat4(0.0);
#if NUM_AREA_LIGHTS > 0
            if (area_light_sample(origin, ng, rng, dir, value)) {
                add_sample(accum, value, dir);
                if (GUIDE_NEE != 0) guide_add(share, value, dir, ng);
            }
#endif
#if HAS_SUN
            if (sun_sample(origin, ng, rng, dir, value)) {
                add_sample(accum, value, dir);
                if (GUIDE_NEE != 0) guide_add(share, value, dir, ng);
            }
#endif
#if ENVIRONMENT_NEE
            float pdf;
            if (environment_sample(origin, ng, rng, dir, value, pdf)) {
                value *= mis_weight(pdf, primary_hemisphere_pdf(dir, ng, guide)) / pdf;
                add_sample(accum, value, dir);
                if (GUIDE_NEE != 0) guide_add(share, value, dir, ng);
            }
#endif
#if HEMISPHERE_RAYS
            vec3 u = vec3(rng_next(rng), rng_next(rng), 0.0);
#if SAMPLING_IS_GUIDED
            u.z = rng_next(rng);  // the mixture's component, the histogram's bin
#endif
            dir = primary_hemisphere_direction(ng, guide, u);
            // Below the horizon (the lobe may go there) the sample is a zero, counted.
            if (dot(dir, ng) > 1e-6) {
                float pdf_dir = primary_hemisphere_pdf(dir, ng, guide);
                value = incident_radiance(origin, dir, pdf_dir, rng) * (1.0 / pdf_dir);
                add_sample(accum, value, dir);
                guide_add(share, value, dir, ng);
            }
#endif
#if SAMPLING == SAMPLING_GUIDED_HISTOGRAM
            float y = dot(share * vec4(1.0), vec4(1.0));  // the sum of its bins
            squares += y * y;
#else
            squares += dot(share[0].xyz, share[0].xyz);
#endif
            hemisphere += share;
        }
        return completed;
}

#if GRADIENT_SAMPLES
// The stratum's one gradient pixel this frame: from a hash of stratum and seed, moved on by
// one pixel every frame, so that no pixel is the gradient pixel on two consecutive frames
// (on a static camera the pixel whose last-frame random numbers are reused always used its
// own).
bool gradient_pixel(ivec2 pixel, uint frame) {
    uvec2 stratum = uvec2(pixel / GRADIENT_STRATUM);
    uint pick = (pcg_hash(stratum.x ^ pcg_hash(stratum.y ^ pcg_hash(u_seed ^ 0x9e3779b9u)))
                 + frame) % uint(GRADIENT_STRATUM * GRADIENT_STRATUM);
    ivec2 within = pixel - ivec2(stratum) * GRADIENT_STRATUM;
    return uint(within.y * GRADIENT_STRATUM + within.x) == pick;
}
#endif

#if SAMPLING == SAMPLING_GUIDED
mat4 load_guide(ivec2 tap) {
    return mat4(texelFetch(guide_history, tap, 0), vec4(0.0), vec4(0.0), vec4(0.0));
}

void store_guide(ivec2 pixel, mat4 mean) {
    imageStore(out_guide, pixel, mean[0]);
}

Guide guide_from(mat4 mean, float moment, float n) {
    return guide_from_mean(mean[0], moment, n);
}
#elif SAMPLING == SAMPLING_GUIDED_HISTOGRAM
// 16 bins in four rgba16f texels (moderngl 5.13 cannot set a uimage2D's unit, which two
// rgba32ui texels of packed halves would need).
mat4 load_guide(ivec2 tap) {
    return mat4(texelFetch(guide_bins0_history, tap, 0), texelFetch(guide_bins1_history, tap, 0),
                texelFetch(guide_bins2_history, tap, 0), texelFetch(guide_bins3_history, tap, 0));
}

void store_guide(ivec2 pixel, mat4 mean) {
    // at most the largest half: a larger mean would be stored as infinite
    imageStore(out_guide_bins0, pixel, min(mean[0], vec4(FP16_MAX)));
    imageStore(out_guide_bins1, pixel, min(mean[1], vec4(FP16_MAX)));
    imageStore(out_guide_bins2, pixel, min(mean[2], vec4(FP16_MAX)));
    imageStore(out_guide_bins3, pixel, min(mean[3], vec4(FP16_MAX)));
}

Guide guide_from(mat4 mean, float moment, float n) {
    return guide_from_bins(mean, moment, n);
}
#endif

#if SAMPLING_IS_GUIDED
// Last frame's guide around the pixel q this one reprojects to (nearest): q's own mean and
// frames (frames = 0 where there is none: first frame, off-screen, disocclusion, a point that
// moved further than u_guide_distance), which this frame's samples extend; and the 3x3
// around q pooled, each tap weighted by its frames, which the guide is fitted to (nine times
// the samples: a mean of few samples has a mean resultant length near 1 whatever the light,
// and a histogram of few samples has empty bins).
void guide_history_at(ivec2 pixel, vec3 position, out mat4 own, out float own_moment,
                      out float own_frames, out mat4 pooled, out float pooled_moment,
                      out float pooled_frames) {
    own = pooled = mat4(0.0);
    own_moment = own_frames = pooled_moment = pooled_frames = 0.0;
    if (u_guide_reset) return;
    ivec2 q = ivec2(floor(vec2(pixel) + 0.5 + texelFetch(gb_motion, pixel, 0).xy));
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            ivec2 tap = q + ivec2(dx, dy);
            if (any(lessThan(tap, ivec2(0))) || any(greaterThanEqual(tap, imageSize(out_v_I))))
                continue;
            vec4 surface = texelFetch(guide_surface_history, tap, 0);
            if (!(surface.w > 0.0) || distance(surface.xyz, position) > u_guide_distance)
                continue;
            mat4 mean = load_guide(tap);
            float moment = texelFetch(guide_moment_history, tap, 0).x;
            pooled += mean * surface.w;
            pooled_moment += moment * surface.w;
            pooled_frames += surface.w;
            if (dx == 0 && dy == 0) {
                own = mean;
                own_moment = moment;
                own_frames = surface.w;
            }
        }
}
#endif

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(pixel, imageSize(out_v_I)))) return;
    vec4 position = texelFetch(gb_position, pixel, 0);
    T accum = init_T();
#if CHUNKED
    if (u_sample_begin > 0u) accum = load_partial(pixel);
#endif
    bool completed = true;
    mat4 hemisphere = mat4(0.0);  // this dispatch's samples' shares of the guide, summed
    float squares = 0.0;
#if SAMPLING_IS_GUIDED
    mat4 guide_mean = mat4(0.0);
    float guide_moment = 0.0, guide_frames = 0.0;
#endif
#if GRADIENT_SAMPLES
    bool gradient = false;
#endif
    if (position.w > 0.0) {
        vec3 ng = fetch_normal(gb_normal_geometric, pixel);
        shading_normal = fetch_normal(gb_normal_shading, pixel);
        geometric_normal = ng;
        vec3 origin = offset_ray_origin(position.xyz, ng, u_ray_offset_floor);
        Rng rng = chunk_rng(pixel);
#if GRADIENT_SAMPLES
        // The gradient pixel shades this surface with last frame's random numbers of the
        // pixel it reprojects to (the same pixel on a static camera): the luma difference
        // to what that pixel stored last frame is then the change of the scene, not noise.
        // These are also its samples this frame (as in A-SVGF): no second shading. Not
        // where the pixel moved: the temporal pass takes the motion floor there, not the
        // gradient, and a sample repeating last frame's at its history would only be noise
        // the blend does not average out (docs/denoiser.md, "A-SVGF as the default"); nor
        // where its history is short (GRADIENT_MIN_HISTORY: after a cut the repeat was a
        // second frame's whole noise, the teleport test).
        vec2 motion = texelFetch(gb_motion, pixel, 0).xy;
        ivec2 previous = ivec2(floor(vec2(pixel) + 0.5 + motion));
        gradient = u_sample_begin == 0u && u_frame > 0u && gradient_pixel(pixel, u_frame)
                   && length(motion) <= MOVED_MIN_PIXELS
                   && all(greaterThanEqual(previous, ivec2(0)))
                   && all(lessThan(previous, imageSize(out_v_I)))
                   && texelFetch(history_length_previous, previous, 0).x
                      >= GRADIENT_MIN_HISTORY;
        if (gradient) rng = rng_init(uvec2(previous), u_frame - 1u, u_seed);
#endif
        Guide guide = NO_GUIDE;
#if SAMPLING_IS_GUIDED
        mat4 pooled;
        float pooled_moment, pooled_frames;
        guide_history_at(pixel, position.xyz, guide_mean, guide_moment, guide_frames, pooled,
                         pooled_moment, pooled_frames);
        // A gradient pixel's directions are those of last frame's pixel only where both
        // used the same strategy: this frame's gradient pixels, and the pixels that are
        // next frame's on a still camera, take the first dispatch's samples unguided.
#if GRADIENT_SAMPLES
        bool unguided = u_sample_begin == 0u
                        && (gradient || gradient_pixel(pixel, u_frame + 1u));
#else
        bool unguided = false;
#endif
        // (the pooled sums as means, of frames x u_guide_samples samples)
        if (!unguided && pooled_frames > 0.0)
            guide = guide_from(pooled * (1.0 / pooled_frames), pooled_moment / pooled_frames,
                               pooled_frames * u_guide_samples);
#endif
#if SAMPLING == SAMPLING_GUIDED_HISTOGRAM
        guide.uniform_share = guide_uniform_share(shading_normal, ng);  // guided or not
#endif
        completed = shade(accum, origin, ng, rng, guide, hemisphere, squares);
    }
#if GRADIENT_SAMPLES
    if (u_sample_begin == 0u) {
        float own = position.w > 0.0 ? signal_luma(accum, fetch_normal(gb_normal_geometric,
                                       pixel)) * float(SPP) / float(u_sample_count)
                                     : 0.0;
        imageStore(out_gradient_luma, pixel, vec4(gradient_luma_texel(own, gradient)));
    }
#endif
#if SAMPLING_IS_GUIDED
    if (u_sample_begin == 0u) {  // the first dispatch's samples update the guide
        float frames = position.w > 0.0 ? min(guide_frames + 1.0, SAMPLING_GUIDE_FRAMES) : 0.0;
        float blend = frames > 0.0 ? 1.0 / frames : 0.0;
        store_guide(pixel, frames > 0.0 ? guide_mean + (hemisphere * (1.0 / float(u_sample_count))
                                                        - guide_mean) * blend
                                        : mat4(0.0));
        imageStore(out_guide_moment, pixel, vec4(frames > 0.0 ? mix(guide_moment, squares
                                                 / float(u_sample_count), blend) : 0.0));
        imageStore(out_guide_surface, pixel, vec4(position.xyz, frames));
    }
#endif
    if (ray_count > 0u) atomicAdd(rays_traced, ray_count);
    if (!completed) atomicAdd(truncated_invocations, 1u);
#if CHUNKED
    if (!u_last_chunk) {
        store_partial(pixel, accum);
        return;
    }
#endif
    T stored = storable_T(accum);
    imageStore(out_v_I, pixel, stored.v_I);
#if SIGNAL_HAS_COCG
    imageStore(out_CoCg, pixel, vec4(stored.CoCg, 0.0, 0.0));
#endif
}
