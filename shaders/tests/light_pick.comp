#version 430
// Test kernel for include/lights.glsl (tests/test_gpu_scene.py): picks a light for each
// random number, as the lighting pass does, and reports the index and its probability.
layout(local_size_x = 64) in;
#include "include/sampling.glsl"
#include "include/lights.glsl"

layout(std430, binding = 0) readonly buffer Randoms { float randoms[]; };
layout(std430, binding = 1) writeonly buffer Picks { vec2 picks[]; };  // (index, probability)
uniform int count;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(count)) return;
    float pick;
    int index = pick_area_light(randoms[i], pick);
    picks[i] = vec2(float(index), pick);
}
