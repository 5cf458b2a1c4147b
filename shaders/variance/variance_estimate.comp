#version 430
// Variance that guides the a-trous filter, VARIANCE_SOURCE:
//   0: SVGF's (section 4.2): temporal moments of the luminance, E[l^2] - E[l]^2, and an
//      edge-aware spatial estimate over (2 u_fallback_radius + 1)^2 pixels (SVGF's 7x7 at
//      3; 3x3 by default, docs/denoiser.md "Motion") while the history is shorter than 4.
//   1: the document's estimate from T alone (ALGORITHM.md section 5), on the averaged T:
//      D = Y^2 - |v|^2, a lower bound on the trace of the sample covariance.
// Both estimate the spread of ONE sample; the a-trous filters the temporally blended signal,
// whose variance is lower. VARIANCE_SCALE_MEAN scales the estimate to that of the blend
// (issue 12, docs/denoiser.md): for n frames of i.i.d. samples the running mean's 1/n, and
// once the blend's floor alpha is reached, the exponential average's alpha / (2 - alpha).
// u_motion_scale: where the pixel moved, its history was resampled at a sub-pixel shift, so
// the moments also hold the spread of the signal over the pixel (w (1 - w) (l_lit -
// l_shadow)^2 at a moving shadow's edge): noise-free input still has it and the a-trous
// then blurs the edge (docs/denoiser.md, "Motion (this session)").
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#include "include/t_storage.glsl"
#include "include/signal_io.glsl"
#include "include/edge_stopping.glsl"
#include "include/edges.glsl"
#include "include/moments.glsl"

uniform sampler2D temporal_v_I;
uniform sampler2D temporal_CoCg;
uniform sampler2D moments_in;
uniform sampler2D history_length_in;
uniform sampler2D gb_depth_derivative;  // the centre's
uniform sampler2D gb_edges;         // the taps' depth, normal and mesh (include/edges.glsl)
uniform sampler2D gb_position;
uniform sampler2D gb_motion;
layout(SCALAR_FORMAT) writeonly uniform image2D out_variance;  // include/moments.glsl

uniform float u_sigma_n;
uniform float u_sigma_z;
uniform float u_alpha;  // the temporal blend's floor (the signal's, not the moments')
uniform float u_motion_scale;
uniform int u_fallback_radius;  // the spatial estimate's window: (2r + 1)^2 (SVGF: 7x7)
uniform float u_alpha_motion;  // the temporal blend's floor where the pixel moved
uniform float u_history_boost;  // variance_history_boost

// The blended mean's variance per unit of one sample's variance, after n frames.
float blend_variance_factor(float n, bool moved) {
#if VARIANCE_SCALE == VARIANCE_SCALE_MEAN
    n = max(n, 1.0);
    float alpha = moved ? max(u_alpha, u_alpha_motion) : u_alpha;
    return 1.0 / n >= alpha ? 1.0 / n : alpha / (2.0 - alpha);
#elif VARIANCE_SCALE == VARIANCE_SCALE_SAMPLE
    return 1.0;
#else
#error unknown VARIANCE_SCALE (app/shared.py ENUMS names the values)
#endif
}

float document_variance(T mean) {
    return max(mean.v_I.w * mean.v_I.w - dot(mean.v_I.xyz, mean.v_I.xyz), 0.0);
}

float spatial_moment_variance(ivec2 pixel, ivec2 size) {
    float depth_derivative = texelFetch(gb_depth_derivative, pixel, 0).x;
    Edge p = fetch_edge(gb_edges, pixel);
    vec2 centre = fetch_moments(moments_in, pixel);
    vec2 sum = vec2(0.0);
    float weight_sum = 0.0;
    for (int dy = -u_fallback_radius; dy <= u_fallback_radius; ++dy)
        for (int dx = -u_fallback_radius; dx <= u_fallback_radius; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
            Edge e = fetch_edge(gb_edges, q);
            if (e.mesh != p.mesh) continue;
            vec2 m = fetch_moments(moments_in, q);
            float phi_depth = max(depth_derivative, 1e-8) * u_sigma_z * length(vec2(dx, dy));
            // Luminance is not trusted yet (that is what is being estimated): a wide phi.
            float w = edge_stopping_weight(p.depth, e.depth,
                                           phi_depth > 0.0 ? 1.0 / phi_depth : 0.0, p.normal,
                                           e.normal, u_sigma_n, centre.x, m.x,
                                           1.0 / (10.0 * (centre.x + 1e-4)));
            sum += w * m;
            weight_sum += w;
        }
    vec2 mean = sum / max(weight_sum, 1e-12);
    return max(mean.y - mean.x * mean.x, 0.0);
}

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = imageSize(out_variance);
    if (any(greaterThanEqual(pixel, size))) return;
    float variance = 0.0;
    if (texelFetch(gb_position, pixel, 0).w > 0.0) {
#if VARIANCE_SOURCE == VARIANCE_SOURCE_T
        variance = document_variance(fetch_signal(temporal_v_I, temporal_CoCg, pixel));
#elif VARIANCE_SOURCE == VARIANCE_SOURCE_MOMENTS
        float history_length = texelFetch(history_length_in, pixel, 0).x;
        if (history_length < 4.0) {
            // Short history: the spatial estimate, boosted as SVGF does.
            variance = spatial_moment_variance(pixel, size) * (4.0 / history_length);
        } else {
            variance = fetch_moments_variance(moments_in, pixel);
        }
#else
#error unknown VARIANCE_SOURCE (app/shared.py ENUMS names the values)
#endif
        vec2 motion = texelFetch(gb_motion, pixel, 0).xy;
        bool moved = length(motion) > MOVED_MIN_PIXELS;
#if VARIANCE_SCALE == VARIANCE_SCALE_MEAN
        variance *= blend_variance_factor(texelFetch(history_length_in, pixel, 0).x, moved);
#endif
        if (moved) variance *= u_motion_scale;
        // A history shorter than u_history_boost frames (a restart, or a light that changes
        // every frame, where asvgf caps it at 1/alpha) filters harder: the a-trous then
        // trades a little blur for the noise of few frames (docs/denoiser.md, stop 20).
        variance *= max(1.0, u_history_boost
                                / max(texelFetch(history_length_in, pixel, 0).x, 1.0));
    }
    imageStore(out_variance, pixel,
               variance_texel(isnan(variance) || isinf(variance) ? 0.0 : variance));
}
