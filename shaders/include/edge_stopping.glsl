// SVGF's edge-stopping weight (Schied et al. 2017, eq. 3-5; Falcor's SVGFCommon):
// depth relative to the screen-space depth derivative, geometric normals by a power,
// luminance relative to the filtered standard deviation.
// exp(-w_luma - w_depth) * pow(n, sigma_n) as one exp2: pow is exp2(sigma_n log2 n) (GLSL
// 4.30, 8.2), so this is one transcendental fewer per tap (4% of an a-trous step on
// llvmpipe); log2(0) = -inf gives the weight 0 of pow(0, sigma_n), and sigma_n = 0 (no
// normal stop) skips the log (0 x -inf would be NaN).
// The stops' scales come as their reciprocals (0: no depth stop), which the callers compute
// once per pixel: two multiplies a tap instead of two divisions (4% of an a-trous step on
// llvmpipe, docs/bench/atrous_kernel.md "Stop 24").
float edge_stopping_weight(float depth_p, float depth_q, float inverse_phi_depth,
                           vec3 normal_p, vec3 normal_q, float sigma_n,
                           float luma_p, float luma_q, float inverse_phi_luma) {
    const float LOG2_E = 1.4426950408889634;
    float w_depth = abs(depth_p - depth_q) * inverse_phi_depth;
    float w_luma = abs(luma_p - luma_q) * inverse_phi_luma;
#if defined(NORMAL_SQUARINGS) && NORMAL_SQUARINGS > 0
    // sigma_n = 2^NORMAL_SQUARINGS exactly (app/passes/atrous.py): pow(n, sigma_n) as that
    // many squarings, cheaper than llvmpipe's log2 (8% of a 5x5 a-trous step at 128).
    float w_normal = clamp(dot(normal_p, normal_q), 0.0, 1.0);
    for (int i = 0; i < NORMAL_SQUARINGS; ++i) w_normal *= w_normal;
    return w_normal * exp2(-(max(w_luma, 0.0) + max(w_depth, 0.0)) * LOG2_E);
#else
    float log2_normal = sigma_n > 0.0
        ? sigma_n * log2(clamp(dot(normal_p, normal_q), 0.0, 1.0)) : 0.0;
    return exp2(log2_normal - (max(w_luma, 0.0) + max(w_depth, 0.0)) * LOG2_E);
#endif
}
