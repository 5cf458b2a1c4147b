#version 430
// One a-trous step over the gradient samples on the stratum grid (A-SVGF's dense gradient):
// a 3x3 B-spline tent at spacing u_step, over the strata that have a sample (max(luma) >= 0;
// gradient_samples.comp), on each of its four channels separately (no edge-stopping: a
// simplification of the paper's). The last step (u_last) also writes what the temporal pass
// uses per stratum: alpha = clamp(GRADIENT_SCALE x |delta| / max(luma), ASVGF_ALPHA_MIN, 1),
// or -1 (the temporal pass then uses SVGF's constant floor) where no stratum within reach
// has a sample; and the luma ratio now / before of the filtered signed delta and luma
// before, within [1 / GRADIENT_RATIO_MAX, GRADIENT_RATIO_MAX] (1 without a sample).
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;

uniform sampler2D gradient_in;
uniform int u_step;
uniform bool u_last;
layout(rgba16f) writeonly uniform image2D out_gradient;
layout(rg16f) writeonly uniform image2D out_alpha;

void main() {
    ivec2 stratum = ivec2(gl_GlobalInvocationID.xy);
    ivec2 strata = textureSize(gradient_in, 0);
    if (any(greaterThanEqual(stratum, strata))) return;
    const float kernel[3] = float[3](0.25, 0.5, 0.25);
    vec4 sum = vec4(0.0);
    float weight_sum = 0.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            ivec2 q = stratum + ivec2(dx, dy) * u_step;
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, strata))) continue;
            vec4 g = texelFetch(gradient_in, q, 0);
            if (g.y < 0.0) continue;  // no sample
            float w = kernel[dx + 1] * kernel[dy + 1];
            sum += w * g;
            weight_sum += w;
        }
    vec4 result = weight_sum > 0.0 ? sum / weight_sum : vec4(0.0, -1.0, 0.0, 0.0);
    imageStore(out_gradient, stratum, result);
    if (u_last) {
        float alpha = -1.0;
        if (result.y >= 0.0)
            alpha = result.y > 0.0 ? clamp(GRADIENT_SCALE * result.x / result.y,
                                           ASVGF_ALPHA_MIN, 1.0) : ASVGF_ALPHA_MIN;
        float ratio = result.w > 0.0 ? clamp((result.w + result.z) / result.w,
                                              1.0 / GRADIENT_RATIO_MAX, GRADIENT_RATIO_MAX) : 1.0;
        imageStore(out_alpha, stratum, vec4(alpha, ratio, 0.0, 0.0));
    }
}
