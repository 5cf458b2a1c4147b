// SVGF's edge-stopping weight (Schied et al. 2017, eq. 3-5; Falcor's SVGFCommon):
// depth relative to the screen-space depth derivative, geometric normals by a power,
// luminance relative to the filtered standard deviation.
float edge_stopping_weight(float depth_p, float depth_q, float phi_depth,
                           vec3 normal_p, vec3 normal_q, float sigma_n,
                           float luma_p, float luma_q, float phi_luma) {
    float w_normal = pow(clamp(dot(normal_p, normal_q), 0.0, 1.0), sigma_n);
    float w_depth = phi_depth > 0.0 ? abs(depth_p - depth_q) / phi_depth : 0.0;
    float w_luma = abs(luma_p - luma_q) / phi_luma;
    return exp(-max(w_luma, 0.0) - max(w_depth, 0.0)) * w_normal;
}
