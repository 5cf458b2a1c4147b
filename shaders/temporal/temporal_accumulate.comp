#version 430
// SVGF temporal accumulation (Schied et al. 2017, section 4.1; Falcor's SVGFReproject):
// V_out = (1/n) T(V) of the document (ALGORITHM.md section 2, step 2) as a running blend.
// The history is reprojected with motion vectors through the 2x2 bilinear taps that pass
// the depth / normal / mesh tests (a 3x3 search if none does); alpha = max(1/n, alpha_min).
// Weights are never negative, so |v| <= Y survives the blend.
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#include "include/t_storage.glsl"
#include "include/signal_io.glsl"

uniform sampler2D current_v_I;
uniform sampler2D current_CoCg;
uniform sampler2D history_v_I;
uniform sampler2D history_CoCg;
uniform sampler2D history_moments;
uniform sampler2D history_length_in;
uniform sampler2D gb_linear_depth;
uniform sampler2D gb_normal_geometric;
uniform sampler2D gb_position;
uniform sampler2D gb_motion;
uniform sampler2D previous_linear_depth;
uniform sampler2D previous_normal_geometric;
uniform sampler2D previous_position;

layout(T_VI_FORMAT) writeonly uniform image2D out_v_I;
#if SIGNAL_HAS_COCG
layout(T_COCG_FORMAT) writeonly uniform image2D out_CoCg;
#endif
layout(rg32f) writeonly uniform image2D out_moments;
layout(r32f) writeonly uniform image2D out_history_length;

uniform float u_alpha;
uniform float u_alpha_moments;
uniform bool u_reset;          // camera cut or resize: every pixel starts over
#if ADAPTIVE_ALPHA
// A-SVGF (app/passes/gradient.py): per GRADIENT_STRATUM^2 stratum, the blend floor from the
// temporal gradient, in [ASVGF_ALPHA_MIN, 1]; -1 where it has no sample (then u_alpha).
uniform sampler2D adaptive_alpha;
#endif

// Can the previous frame's pixel q stand in for this pixel's surface?
bool history_valid(ivec2 q, float depth, float depth_derivative, vec3 normal, float mesh) {
    if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, textureSize(gb_position, 0))))
        return false;
    if (texelFetch(previous_position, q, 0).w != mesh) return false;
    float previous_depth = texelFetch(previous_linear_depth, q, 0).x;
    // Depth within a tolerance scaled by the depth derivative (Falcor: 10 derivatives).
    if (abs(depth - previous_depth) > 10.0 * (depth_derivative + 1e-2 * depth)) return false;
    return dot(normal, texelFetch(previous_normal_geometric, q, 0).xyz) > 0.9;
}

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = imageSize(out_v_I);
    if (any(greaterThanEqual(pixel, size))) return;
    T current = fetch_signal(current_v_I, current_CoCg, pixel);
    vec3 ng = texelFetch(gb_normal_geometric, pixel, 0).xyz;
    float l = signal_luma(current, ng);
    vec2 sample_moments = vec2(l, l * l);

    float mesh = texelFetch(gb_position, pixel, 0).w;
    vec2 depth = texelFetch(gb_linear_depth, pixel, 0).xy;
    T history = init_T();
    vec2 moments = vec2(0.0);
    float length_sum = 0.0, weight_sum = 0.0;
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
            moments += w * texelFetch(history_moments, q, 0).xy;
            length_sum += w * texelFetch(history_length_in, q, 0).x;
            weight_sum += w;
        }
        if (weight_sum < 1e-3) {  // no bilinear tap fits: search the 3x3 around it
            ivec2 nearest = ivec2(floor(previous));
            history = init_T(); moments = vec2(0.0); length_sum = weight_sum = 0.0;
            for (int dy = -1; dy <= 1; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    ivec2 q = nearest + ivec2(dx, dy);
                    if (!history_valid(q, depth.x, depth.y, ng, mesh)) continue;
                    accumulate_T(history, fetch_signal(history_v_I, history_CoCg, q), 1.0);
                    moments += texelFetch(history_moments, q, 0).xy;
                    length_sum += texelFetch(history_length_in, q, 0).x;
                    weight_sum += 1.0;
                }
        }
    }
    float history_length = 1.0;
    T blended = current;
    if (weight_sum >= 1e-3) {
        float inverse = 1.0 / weight_sum;
        history = scaleT(history, inverse);
        history_length = min(length_sum * inverse + 1.0, MAX_HISTORY);
        float alpha_floor = u_alpha;
#if ADAPTIVE_ALPHA
        float adaptive = texelFetch(adaptive_alpha, pixel / GRADIENT_STRATUM, 0).x;
        if (adaptive > 0.0) {
            alpha_floor = adaptive;
            // The history then holds about 1/alpha frames' worth: the following frames
            // blend as after a restart (1/n), not with the floor of a long history.
            history_length = min(history_length, 1.0 / adaptive);
        }
#endif
        float alpha = max(1.0 / history_length, alpha_floor);
        float alpha_m = max(1.0 / history_length, u_alpha_moments);
        blended = mix_T(history, current, alpha);
        sample_moments = mix(moments * inverse, sample_moments, alpha_m);
    }
    T stored = storable_T(blended);
    imageStore(out_v_I, pixel, stored.v_I);
#if SIGNAL_HAS_COCG
    imageStore(out_CoCg, pixel, vec4(stored.CoCg, 0.0, 0.0));
#endif
    bool finite = !any(isnan(sample_moments)) && !any(isinf(sample_moments));
    imageStore(out_moments, pixel, vec4(finite ? sample_moments : vec2(0.0), 0.0, 0.0));
    imageStore(out_history_length, pixel, vec4(history_length));
}
