#version 430
// Test kernel for the hard cases (tests/test_hard_cases.py): projections of given T, and
// storable_T of blends and of encoded RGB, written through the real storage format.
layout(local_size_x = 64) in;
#include "include/t_storage.glsl"
#include "include/signal.glsl"

struct Item { vec4 a_v_I; vec4 a_CoCg_s; vec4 b_v_I; vec4 b_CoCg; vec4 N; vec4 Ng; vec4 rgb; };
layout(std430, binding = 0) readonly buffer Items { Item items[]; };
layout(std430, binding = 1) writeonly buffer Projections { vec4 projections[]; };  // 7 each
layout(binding = 0, T_VI_FORMAT) writeonly uniform image2D stored_v_I;    // row 0: blend,
layout(binding = 1, T_COCG_FORMAT) writeonly uniform image2D stored_CoCg;  // row 1: encoded
uniform int count;

void store(int i, int row, T value) {
    T stored = storable_T(value);
    imageStore(stored_v_I, ivec2(i, row), stored.v_I);
    imageStore(stored_CoCg, ivec2(i, row), vec4(stored.CoCg, 0.0, 0.0));
}

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= count) return;
    Item item = items[i];
    T a = T(item.a_v_I, item.a_CoCg_s.xy);
    T b = T(item.b_v_I, item.b_CoCg.xy);
    vec3 N = item.N.xyz, Ng = item.Ng.xyz;
    projections[7 * i + 0] = vec4(project_T_irradiance(a, N), 0.0);
    projections[7 * i + 1] = vec4(project_T_irradiance_quarter(a, N), 0.0);
    projections[7 * i + 2] = vec4(project_T_irradiance_hemisphere(a, N, Ng), 0.0);
    projections[7 * i + 3] = vec4(project_T_irradiance_scale_free(a, N), 0.0);
    projections[7 * i + 4] = vec4(project_SH_irradiance_linear(a, N), 0.0);
    projections[7 * i + 5] = vec4(project_T_irradiance_hemisphere_ring(a, N, Ng), 0.0);
    projections[7 * i + 6] = vec4(project_SH_irradiance_nonlinear(a, N), 0.0);
    store(i, 0, mix_T(a, b, item.a_CoCg_s.z));
    store(i, 1, irradiance_to_T(item.rgb.rgb, N));
}
