#version 430
// SVGF temporal accumulation (Schied et al. 2017, section 4.1; Falcor's SVGFReproject):
// V_out = (1/n) T(V) of the document (ALGORITHM.md section 2, step 2) as a running blend.
// The history is reprojected with motion vectors through the 2x2 bilinear taps that pass
// the depth / normal / mesh tests (a 3x3 search if none does); alpha = max(1/n, alpha_min).
// The search runs in a dispatch of its own (TEMPORAL_FALLBACK = 1) over only the pixels the
// main one (0) listed: llvmpipe runs a branch's body for every SIMD batch, taken or not,
// and the search was about 40% of the pass on a static frame that never takes it.
// Weights are never negative, so |v| <= Y survives the blend.
// Before the blend (include/rectify.glsl, both off at 0): the history is clamped to the
// current 3x3 neighbourhood's linear luma mean +- u_history_clamp standard deviations, and
// this frame's sample to u_firefly_clamp x the larger of the history's luma and the mean
// luma of its 8 neighbours (only where there is history: --accumulate never runs this pass).
// The moments come from the valid tap of largest bilinear weight (u_moments_nearest): a
// bilinear mix of moments across a lighting edge is variance w (1 - w) (l_a - l_b)^2 that
// no sample has, and it opens the a-trous luminance stop along the edge (docs/denoiser.md).
// u_alpha_motion: the blend floor where the pixel moved (a history resampled at sub-pixel
// shifts every frame stands for the light around the pixel, not at its centre).
// CATMULL_ROM: the history itself through the 4x4 Catmull-Rom taps where they all pass
// the tests (include/history_resample.glsl); the moments and the length stay bilinear.
// CATMULL_ROM, HISTORY_CLAMP and FIREFLY_CLAMP are defines, not uniforms, because llvmpipe
// pays for a branch's body whether or not a uniform turns it off: the two clamps' 3x3
// neighbourhood and the Catmull-Rom taps, all off by default, were 30% of the pass.
#if TEMPORAL_FALLBACK
layout(local_size_x = FALLBACK_GROUP) in;  // WORKGROUP_SIZE^2, as a literal
#else
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#endif
#include "include/t_storage.glsl"
#include "include/signal_io.glsl"
#include "include/rectify.glsl"
#include "include/edges.glsl"
#include "include/history_resample.glsl"
#include "include/moments.glsl"

uniform sampler2D current_v_I;
uniform sampler2D current_CoCg;
uniform sampler2D history_v_I;
uniform sampler2D history_CoCg;
uniform sampler2D history_moments;
uniform sampler2D history_length_in;
uniform sampler2D gb_edges;  // this frame's depth (edge_depth; include/edges.glsl)
uniform sampler2D gb_depth_derivative;
uniform sampler2D gb_normal_geometric;
uniform sampler2D gb_position;
uniform sampler2D gb_motion;
uniform sampler2D previous_edges;  // last frame's depth, normal and mesh (edges.glsl)

layout(T_VI_FORMAT) writeonly uniform image2D out_v_I;
#if SIGNAL_HAS_COCG
layout(T_COCG_FORMAT) writeonly uniform image2D out_CoCg;
#endif
layout(T_COCG_FORMAT) writeonly uniform image2D out_moments;  // include/moments.glsl
layout(SCALAR_FORMAT) writeonly uniform image2D out_history_length;

uniform float u_alpha;
uniform float u_alpha_moments;
uniform bool u_reset;          // camera cut or resize: every pixel starts over
#if HISTORY_CLAMP
uniform float u_history_clamp; // k of mean +- k sigma
#endif
#if FIREFLY_CLAMP
uniform float u_firefly_clamp; // c of the sample's luma <= c x reference
#endif
uniform bool u_moments_nearest;
uniform float u_alpha_motion;
// The pixels whose bilinear taps all failed, for the search's dispatch; the main dispatch
// appends them and counts its workgroups (the indirect dispatch's arguments): the pass
// zeroes count and groups.x (groups.yz = 1) before it.
layout(std430, binding = TEMPORAL_FALLBACK_BINDING) buffer FallbackPixels {
    uvec3 fallback_groups;
    uint fallback_count;
    uint fallback_pixels[];  // x | y << 16
};
#if ADAPTIVE_ALPHA
// A-SVGF (app/passes/gradient.py): per GRADIENT_STRATUM^2 stratum, the blend floor from the
// temporal gradient, in [ASVGF_ALPHA_MIN, 1]; -1 where it has no sample (then u_alpha); and
// the strata's luma ratio now / before (gradient_atrous.comp).
uniform sampler2D adaptive_alpha;
uniform bool u_history_rescale;  // history_rescale = gradient
#endif

// Can the previous frame's pixel q stand in for this pixel's surface?
bool history_valid(ivec2 q, float depth, float depth_derivative, vec3 normal, float mesh) {
    if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, textureSize(gb_position, 0))))
        return false;
    Edge previous = fetch_edge(previous_edges, q);
    if (previous.mesh != edge_mesh(mesh)) return false;
    float previous_depth = previous.depth;
    // Depth within a tolerance scaled by the depth derivative (Falcor: 10 derivatives).
    if (abs(depth - previous_depth) > 10.0 * (depth_derivative + 1e-2 * depth)) return false;
    return dot(normal, previous.normal) > 0.9;
}

// The history at the bilinear footprint's corner + f through the Catmull-Rom taps; false
// (and the bilinear history stays) where a tap of non-zero weight fails history_valid.
bool catmull_rom_history(ivec2 corner, vec2 f, vec2 depth, vec3 normal, float mesh,
                         out T sharp) {
    vec4 wx = catmull_rom_weights(f.x), wy = catmull_rom_weights(f.y);
    sharp = init_T();
    T low = T(vec4(3.4e38), vec2(3.4e38)), high = T(vec4(-3.4e38), vec2(-3.4e38));
    for (int j = 0; j < 4; ++j)
        for (int i = 0; i < 4; ++i) {
            float w = wx[i] * wy[j];
            if (w == 0.0) continue;
            ivec2 q = corner + ivec2(i - 1, j - 1);
            if (!history_valid(q, depth.x, depth.y, normal, mesh)) return false;
            T tap = fetch_signal(history_v_I, history_CoCg, q);
            accumulate_T(sharp, tap, w);
            if (i == 1 || i == 2) if (j == 1 || j == 2) {  // a bilinear tap
                low = T(min(low.v_I, tap.v_I), min(low.CoCg, tap.CoCg));
                high = T(max(high.v_I, tap.v_I), max(high.CoCg, tap.CoCg));
            }
        }
    sharp = clamp_to_taps(sharp, low, high);
    return true;
}

void temporal(ivec2 pixel, ivec2 size) {
    T current = fetch_signal(current_v_I, current_CoCg, pixel);
    vec3 ng = fetch_normal(gb_normal_geometric, pixel);
    float l = signal_luma(current, ng);

    float mesh = texelFetch(gb_position, pixel, 0).w;
    // The current frame's 8 neighbours on the same surface: luma sum and sum of squares.
    float neighbour_sum = 0.0, neighbour_linear = 0.0, neighbour_squares = 0.0;
    float neighbours = 0.0;
#if HISTORY_CLAMP || FIREFLY_CLAMP
    if (mesh > 0.0)
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                ivec2 q = pixel + ivec2(dx, dy);
                if ((dx == 0 && dy == 0) || any(lessThan(q, ivec2(0)))
                    || any(greaterThanEqual(q, size))
                    || texelFetch(gb_position, q, 0).w != mesh) continue;
                T tap = fetch_signal(current_v_I, current_CoCg, q);
                float lq = signal_luma(tap, fetch_normal(gb_normal_geometric, q));
                float yq = linear_luma(tap);
                if (isnan(lq) || isinf(lq) || isnan(yq) || isinf(yq)) continue;  // poison
                neighbour_sum += lq;
                neighbour_linear += yq;
                neighbour_squares += yq * yq;
                neighbours += 1.0;
            }
#endif
    vec2 depth = vec2(edge_depth(texelFetch(gb_edges, pixel, 0)),
                      texelFetch(gb_depth_derivative, pixel, 0).x);
    T history = init_T();
    vec2 moments = vec2(0.0);
    float length_sum = 0.0, weight_sum = 0.0, largest = 0.0;
    vec2 nearest_moments = vec2(0.0);
    if (!u_reset && mesh > 0.0) {
        vec2 previous = vec2(pixel) + 0.5 + texelFetch(gb_motion, pixel, 0).xy;
        vec2 base = previous - 0.5;
        ivec2 corner = ivec2(floor(base));
        vec2 f = base - vec2(corner);
        for (int i = 0; i < 4; ++i) {
            ivec2 offset = ivec2(i & 1, i >> 1);
            ivec2 q = corner + offset;
            float w = (offset.x == 1 ? f.x : 1.0 - f.x) * (offset.y == 1 ? f.y : 1.0 - f.y);
            if (w <= 0.0 || !history_valid(q, depth.x, depth.y, ng, mesh)) continue;
            accumulate_T(history, fetch_signal(history_v_I, history_CoCg, q), w);
            vec2 m = fetch_moments(history_moments, q);
            moments += w * m;
            if (w > largest) { largest = w; nearest_moments = m; }
            length_sum += w * texelFetch(history_length_in, q, 0).x;
            weight_sum += w;
        }
#if CATMULL_ROM
        T sharp;
        if (weight_sum >= 1e-3 && catmull_rom_history(corner, f, depth, ng, mesh, sharp))
            history = scaleT(sharp, weight_sum);  // normalised again below
#endif
#if TEMPORAL_FALLBACK
        if (weight_sum < 1e-3) {  // no bilinear tap fits: search the 3x3 around it
            ivec2 nearest = ivec2(floor(previous));
            history = init_T(); moments = vec2(0.0); length_sum = weight_sum = 0.0;
            for (int dy = -1; dy <= 1; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    ivec2 q = nearest + ivec2(dx, dy);
                    if (!history_valid(q, depth.x, depth.y, ng, mesh)) continue;
                    accumulate_T(history, fetch_signal(history_v_I, history_CoCg, q), 1.0);
                    moments += fetch_moments(history_moments, q);
                    length_sum += texelFetch(history_length_in, q, 0).x;
                    weight_sum += 1.0;
                }
        }
#else
        if (weight_sum < 1e-3) {  // written as no history here, then by the search's dispatch
            uint slot = atomicAdd(fallback_count, 1u);
            fallback_pixels[slot] = uint(pixel.x) | uint(pixel.y) << 16;
            if (slot % uint(FALLBACK_GROUP) == 0u)
                atomicAdd(fallback_groups.x, 1u);
        }
#endif
    }
    float history_length = 1.0;
    T blended = current;
    vec2 sample_moments = vec2(l, l * l);
    if (weight_sum >= 1e-3) {
        float inverse = 1.0 / weight_sum;
        history = scaleT(history, inverse);
#if HISTORY_CLAMP
        {
            float y = linear_luma(current);
            float yc = isnan(y) || isinf(y) ? 0.0 : y, nc = yc == y ? 1.0 : 0.0;
            float mean = (neighbour_linear + yc) / max(neighbours + nc, 1.0);
            float sigma = sqrt(max((neighbour_squares + yc * yc) / max(neighbours + nc, 1.0)
                                   - mean * mean, 0.0));
            history = clamp_signal_luma(history, linear_luma(history),
                                        mean - u_history_clamp * sigma,
                                        mean + u_history_clamp * sigma);
        }
#endif
#if FIREFLY_CLAMP
        float history_luma = signal_luma(history, ng);
        float reference = max(history_luma, neighbour_sum / max(neighbours, 1.0));
        current = clamp_signal_luma(current, l, 0.0, u_firefly_clamp * reference);
        l = signal_luma(current, ng);
        sample_moments = vec2(l, l * l);
#endif
        history_length = min(length_sum * inverse + 1.0, MAX_HISTORY);
        float alpha_floor = u_alpha;
        bool moved = length(texelFetch(gb_motion, pixel, 0).xy) > MOVED_MIN_PIXELS;
#if ADAPTIVE_ALPHA
        vec2 adaptive_ratio = texelFetch(adaptive_alpha, pixel / GRADIENT_STRATUM, 0).xy;
        float adaptive = adaptive_ratio.x;
        if (adaptive > 0.0) {
            // A moving pixel has no gradient sample of its own (its re-shade would differ
            // by the point's sub-pixel change too), but the filtered alpha of the static
            // strata around it sees a light change there: it may raise the motion floor
            // below, never lower it (the gradient in place of the floor let the resampling
            // blur build up: animated 128x128 lighting 0.245 against 0.086), and a light
            // switched off then leaves the moving box at once (docs/denoiser.md, stop 20).
            alpha_floor = adaptive;
            // The history then holds about 1/alpha frames' worth: the following frames
            // blend as after a restart (1/n), not with the floor of a long history.
            if (!moved) {
                history_length = min(history_length, 1.0 / adaptive);
                if (u_history_rescale) {
                    // The light changed by this ratio since last frame (the strata's mean
                    // re-shaded luma over their mean luma then): the history follows it
                    // instead of lagging by about 1/alpha frames of the change.
                    float ratio = adaptive_ratio.y;
                    history = scaleT(history, ratio);
                    moments *= vec2(ratio, ratio * ratio);
                    nearest_moments *= vec2(ratio, ratio * ratio);
                }
            }
        }
#endif
        if (moved) alpha_floor = max(alpha_floor, u_alpha_motion);
        float alpha = max(1.0 / history_length, alpha_floor);
        float alpha_m = max(1.0 / history_length, u_alpha_moments);
        blended = mix_T(history, current, alpha);
        // (the 3x3 search's taps weigh alike: there the mean of its taps stays)
        vec2 previous_moments = u_moments_nearest && largest > 0.0 ? nearest_moments
                                                                    : moments * inverse;
        sample_moments = mix(previous_moments, sample_moments, alpha_m);
    }
    T stored = storable_T(blended);
    imageStore(out_v_I, pixel, stored.v_I);
#if SIGNAL_HAS_COCG
    imageStore(out_CoCg, pixel, vec4(stored.CoCg, 0.0, 0.0));
#endif
    bool finite = !any(isnan(sample_moments)) && !any(isinf(sample_moments));
    imageStore(out_moments, pixel, moments_texel(finite ? sample_moments : vec2(0.0)));
    imageStore(out_history_length, pixel, vec4(history_length));
}

void main() {
    ivec2 size = imageSize(out_v_I);
#if TEMPORAL_FALLBACK
    uint index = gl_GlobalInvocationID.x;
    if (index >= fallback_count) return;
    uint xy = fallback_pixels[index];
    temporal(ivec2(xy & 0xFFFFu, xy >> 16), size);
#else
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(pixel, size))) return;
    temporal(pixel, size);
#endif
}
