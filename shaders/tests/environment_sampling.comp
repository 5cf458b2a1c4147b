#version 430
// Test kernel for include/environment_sampling.glsl (tests/test_environment.py): per item,
// a sample for its two uniform numbers (direction, its pdf, whether one was drawn) and the
// pdf and radiance at its given direction.
layout(local_size_x = 64) in;
#include "include/environment_sampling.glsl"

// per item: (xi, 0, 0), (dir, 0)
layout(std430, binding = 0) readonly buffer Items { vec4 items[]; };
// per item: (sampled dir, its pdf), (drawn, pdf at the given dir, 0, 0), (radiance there, 0)
layout(std430, binding = 1) writeonly buffer Results { vec4 results[]; };
uniform int count;

void main() {
    int k = int(gl_GlobalInvocationID.x);
    if (k >= count) return;
    vec3 dir = vec3(0.0);
    float pdf = 0.0;
    bool drawn = sample_environment(items[2 * k].xy, dir, pdf);
    results[3 * k] = vec4(dir, pdf);
    vec3 given = items[2 * k + 1].xyz;
    results[3 * k + 1] = vec4(drawn ? 1.0 : 0.0, environment_pdf(given), 0.0, 0.0);
    results[3 * k + 2] = vec4(environment_radiance(given), 0.0);
}
