#version 430
// Test kernel for include/octahedral.glsl, include/edges.glsl and include/float_rounding.glsl
// (tests/test_packing.py): per item, a normal and a position.w, three values >= 0 and a depth.
layout(local_size_x = 64) in;
#include "include/edges.glsl"
#include "include/float_rounding.glsl"

layout(std430, binding = 0) readonly buffer Items { vec4 items[]; };  // (normal, mesh), (x, depth)
// Six vec4 per item: (octahedral_encode, 0, 0), (unpack_edge's normal, its mesh class),
// (normal_texel, 0, 0), (x to fp16's nearest, 0), (x to r11f_g11f_b10f's, 0), pack_edge.
layout(std430, binding = 1) writeonly buffer Results { vec4 results[]; };
uniform int count;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(count)) return;
    vec4 item = items[2u * i];
    vec3 x = items[2u * i + 1u].xyz;
    vec4 texel = pack_edge(items[2u * i + 1u].w, item.xyz, item.w);
    Edge edge = unpack_edge(texel);
    results[6u * i] = vec4(octahedral_encode(item.xyz), 0.0, 0.0);
    results[6u * i + 1u] = vec4(edge.normal, edge.mesh);
    results[6u * i + 2u] = vec4(normal_texel(item.xyz), 0.0, 0.0);
    results[6u * i + 3u] = vec4(nearest_float(x, ivec3(10), ivec3(-24)), 0.0);
    results[6u * i + 4u] = vec4(nearest_float(x, ivec3(6, 6, 5), ivec3(-20, -20, -19)), 0.0);
    results[6u * i + 5u] = texel;
}
