#version 430
// One a-trous wavelet step of SVGF (section 4.3): 5x5 B3-spline taps at spacing u_step,
// weighted by edge_stopping_weight with the 3x3-blurred variance at the centre. All signal
// channels (v_I and CoCg) share the weights: non-negative weights keep |v| <= Y.
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#include "include/t_storage.glsl"
#include "include/signal_io.glsl"
#include "include/edge_stopping.glsl"

uniform sampler2D in_v_I;
uniform sampler2D in_CoCg;
uniform sampler2D in_variance;
uniform sampler2D gb_linear_depth;
uniform sampler2D gb_normal_geometric;
uniform sampler2D gb_position;
layout(T_VI_FORMAT) writeonly uniform image2D out_v_I;
#if SIGNAL_HAS_COCG
layout(T_COCG_FORMAT) writeonly uniform image2D out_CoCg;
#endif
layout(r32f) writeonly uniform image2D out_variance;

uniform int u_step;
uniform float u_sigma_z;
uniform float u_sigma_n;
uniform float u_sigma_l;

const float B3[3] = float[3](3.0 / 8.0, 1.0 / 4.0, 1.0 / 16.0);

bool inside(ivec2 q, ivec2 size) {
    return all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, size));
}

// 3x3 Gaussian of the variance: a steadier guide than one noisy value (SVGF 4.3).
float blurred_variance(ivec2 pixel, ivec2 size) {
    const float k[2] = float[2](1.0 / 4.0, 1.0 / 8.0);
    float sum = 0.0, weight_sum = 0.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (!inside(q, size)) continue;
            float w = k[abs(dx)] * k[abs(dy)];
            sum += w * texelFetch(in_variance, q, 0).x;
            weight_sum += w;
        }
    return sum / weight_sum;
}

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = imageSize(out_v_I);
    if (any(greaterThanEqual(pixel, size))) return;
    T centre = fetch_signal(in_v_I, in_CoCg, pixel);
    float centre_variance = texelFetch(in_variance, pixel, 0).x;
    float mesh = texelFetch(gb_position, pixel, 0).w;
    T result = centre;
    float variance = centre_variance;
    if (mesh > 0.0) {
        vec2 depth = texelFetch(gb_linear_depth, pixel, 0).xy;
        vec3 ng = texelFetch(gb_normal_geometric, pixel, 0).xyz;
        float luma_p = signal_luma(centre, ng);
        float phi_luma = u_sigma_l * sqrt(max(blurred_variance(pixel, size), 0.0) + 1e-10);
        float phi_depth = max(depth.y, 1e-8) * u_sigma_z * float(u_step);
        T sum = init_T();
        float weight_sum = 0.0, variance_sum = 0.0;
        for (int dy = -2; dy <= 2; ++dy)
            for (int dx = -2; dx <= 2; ++dx) {
                ivec2 q = pixel + ivec2(dx, dy) * u_step;
                if (!inside(q, size) || texelFetch(gb_position, q, 0).w <= 0.0) continue;
                T tap = fetch_signal(in_v_I, in_CoCg, q);
                float kernel = B3[abs(dx)] * B3[abs(dy)];
                float w = kernel;
                if (dx != 0 || dy != 0) {
                    vec3 ng_q = texelFetch(gb_normal_geometric, q, 0).xyz;
                    w *= edge_stopping_weight(depth.x, texelFetch(gb_linear_depth, q, 0).x,
                                              phi_depth * length(vec2(dx, dy)), ng, ng_q,
                                              u_sigma_n, luma_p, signal_luma(tap, ng_q),
                                              phi_luma);
                }
                accumulate_T(sum, tap, w);
                weight_sum += w;
                variance_sum += w * w * texelFetch(in_variance, q, 0).x;
            }
        result = scaleT(sum, 1.0 / weight_sum);  // the centre's weight keeps this > 0
        variance = variance_sum / (weight_sum * weight_sum);
    }
    T stored = storable_T(result);
    imageStore(out_v_I, pixel, stored.v_I);
#if SIGNAL_HAS_COCG
    imageStore(out_CoCg, pixel, vec4(stored.CoCg, 0.0, 0.0));
#endif
    imageStore(out_variance, pixel, vec4(variance));
}
