#version 430
// Test kernel for include/primary_sampling.glsl (tests/test_sampling.py), compiled per
// SAMPLING: per item, the strategy's direction for the uniform numbers inputs[2i] (xyz) and
// its pdf, and the pdf of the direction inputs[2i + 1] (xyz). guided's guide is fitted to
// the mean u_T over u_samples samples whose mean y^2 is u_moment, guided_histogram's to the
// bins' means u_bins over u_samples samples whose mean y^2 is u_moment.
layout(local_size_x = 64) in;
#include "include/primary_sampling.glsl"

layout(std430, binding = 0) readonly buffer Inputs { vec4 inputs[]; };   // 2 per item
layout(std430, binding = 1) writeonly buffer Outputs { vec4 outputs[]; }; // 3 per item
uniform int count;
uniform vec3 u_ng;
uniform float u_samples;
uniform float u_moment;
#if SAMPLING == SAMPLING_GUIDED_HISTOGRAM
uniform mat4 u_bins;  // bin b at [b / 4][b % 4]
uniform vec3 u_shading;  // the shading normal, which sets the uniform share
#else
uniform vec4 u_T;  // (v, Y) the guide is fitted to
#endif

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= count) return;
#if SAMPLING == SAMPLING_GUIDED_HISTOGRAM
    Guide guide = guide_from_bins(u_bins, u_moment, u_samples);
    guide.uniform_share = guide_uniform_share(u_shading, u_ng);
#else
    Guide guide = guide_from_mean(u_T, u_moment, u_samples);
#endif
    vec3 dir = primary_hemisphere_direction(u_ng, guide, inputs[2 * i].xyz);
    outputs[3 * i] = vec4(dir, primary_hemisphere_pdf(dir, u_ng, guide));
#if SAMPLING == SAMPLING_GUIDED_HISTOGRAM
    // item i also reports bin i % 16's probability, and the bin of its direction
    int b = i % GUIDE_BINS;
    outputs[3 * i + 1] = vec4(primary_hemisphere_pdf(inputs[2 * i + 1].xyz, u_ng, guide),
                              guide.p[b / 4][b % 4], 0.0, 0.0);
    outputs[3 * i + 2] = vec4(float(guide_bin(inputs[2 * i + 1].xyz, u_ng)), 0.0, 0.0, 0.0);
#else
    outputs[3 * i + 1] = vec4(primary_hemisphere_pdf(inputs[2 * i + 1].xyz, u_ng, guide),
                              guide.lobe, 0.0, 0.0);
    outputs[3 * i + 2] = vec4(guide.axis, guide.kappa);
#endif
}
