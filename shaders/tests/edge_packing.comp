#version 430
// Test kernel for include/octahedral.glsl and include/edges.glsl (tests/test_packing.py):
// per item (a normal and a position.w), the octahedral encoding, the packed edge texel,
// what unpack_edge reads back from it, and the G-buffer's normal texel.
layout(local_size_x = 64) in;
#include "include/edges.glsl"

layout(std430, binding = 0) readonly buffer Items { vec4 items[]; };  // normal xyz, mesh
// Three vec4 per item: (encoding, packed texel), (decoded normal, mesh class),
// (normal_texel, 0, 0).
layout(std430, binding = 1) writeonly buffer Results { vec4 results[]; };
uniform int count;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(count)) return;
    vec4 item = items[i];
    vec2 texel = pack_edge(float(i) + 0.5, item.xyz, item.w);
    Edge edge = unpack_edge(texel);
    results[3u * i] = vec4(octahedral_encode(item.xyz), texel);
    results[3u * i + 1u] = vec4(edge.normal, edge.mesh);
    results[3u * i + 2u] = vec4(normal_texel(item.xyz), 0.0, 0.0);
}
