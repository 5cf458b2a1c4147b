#version 430
// Test kernel for include/ray_offset.glsl (tests/test_ray_offset.py): per item a point and
// a normal, (p, floor_offset), (n, 0); writes offset_ray_origin(p, n, floor_offset).
layout(local_size_x = 64) in;
#include "include/ray_offset.glsl"

layout(std430, binding = 0) readonly buffer Items { vec4 items[]; };
layout(std430, binding = 1) writeonly buffer Results { vec4 results[]; };
uniform int count;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(count)) return;
    vec4 p = items[2u * i];
    results[i] = vec4(offset_ray_origin(p.xyz, items[2u * i + 1u].xyz, p.w), 0.0);
}
