#version 430
// Test and bench kernel for include/bvh.glsl (tests/test_bvh.py, scripts/bench_bvh.py): one
// ray per invocation; TRACE_CLOSEST / TRACE_ANY = 0 leave that query out (for timing).
// QUERY_SLOTS = 1 instead reports triangle_material and triangle_normal of slot i, so that
// zero-area triangles, which no ray hits, are covered too.
layout(local_size_x = 64) in;
#include "include/bvh.glsl"

#ifndef TRACE_CLOSEST
#define TRACE_CLOSEST 1
#endif
#ifndef TRACE_ANY
#define TRACE_ANY 1
#endif
#ifndef QUERY_SLOTS
#define QUERY_SLOTS 0
#endif

layout(std430, binding = 0) readonly buffer Rays { vec4 rays[]; };  // (origin, t_max), (dir, 0)
struct TraceResult {
    float t;          // closest hit, +inf on a miss
    int triangle;     // original triangle index, -1 on a miss
    int material;
    uint any_hit;     // trace_any's answer
    vec4 normal;      // triangle_normal, xyz
    vec2 barycentric;
    vec2 unused;      // std430 pads the struct to 16 bytes
};
layout(std430, binding = 1) writeonly buffer Results { TraceResult results[]; };
layout(std430, binding = 2) readonly buffer Order { int order[]; };  // slot -> original
uniform int count;

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= count) return;
    TraceResult result = TraceResult(uintBitsToFloat(0x7F800000u), -1, -1, 0u, vec4(0.0),
                                     vec2(0.0), vec2(0.0));
#if QUERY_SLOTS
    result.material = triangle_material(i);
    result.normal = vec4(triangle_normal(i), 0.0);
#else
    vec4 origin = rays[2 * i], dir = rays[2 * i + 1];
#if TRACE_CLOSEST
    Hit hit;
    if (trace_closest(origin.xyz, dir.xyz, origin.w, hit)) {
        result.t = hit.t;
        result.triangle = order[hit.triangle];
        result.material = triangle_material(hit.triangle);
        result.normal = vec4(triangle_normal(hit.triangle), 0.0);
        result.barycentric = hit.barycentric;
    }
#endif
#if TRACE_ANY
    result.any_hit = trace_any(origin.xyz, dir.xyz, origin.w) ? 1u : 0u;
#endif
#endif
    results[i] = result;
}
