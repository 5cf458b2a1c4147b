#version 430
// Test kernel: runs the T library on buffers of inputs (tests/test_tmath.py).
// STAGE 0 encodes and combines into stored images; STAGE 1 projects the stored T.
layout(local_size_x = 64) in;
#include "include/t_storage.glsl"
#include "include/t_projection.glsl"

layout(std430, binding = 0) readonly buffer Inputs { vec4 inputs[]; }; // 8 vec4 per item
layout(std430, binding = 1) writeonly buffer Outputs { vec4 outputs[]; }; // 3 vec4 per item
layout(binding = 0, T_VI_FORMAT) uniform image2D stored_v_I;   // x = item, y = which T
layout(binding = 1, T_COCG_FORMAT) uniform image2D stored_CoCg;
uniform int count;

void store(int i, int row, T value) {
    imageStore(stored_v_I, ivec2(i, row), value.v_I);
    imageStore(stored_CoCg, ivec2(i, row), vec4(value.CoCg, 0.0, 0.0));
}

T load(int i, int row) {
    T value;
    value.v_I = imageLoad(stored_v_I, ivec2(i, row));
    value.CoCg = imageLoad(stored_CoCg, ivec2(i, row)).xy;
    return value;
}

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= count) return;
    vec4 rgb_a = inputs[8 * i + 0], dir_a = inputs[8 * i + 1];
    vec4 rgb_b = inputs[8 * i + 2], dir_b = inputs[8 * i + 3];
    vec3 N = inputs[8 * i + 4].xyz, Ng = inputs[8 * i + 5].xyz;
    float s = inputs[8 * i + 6].x, scale = inputs[8 * i + 6].y;
#if STAGE == 0
    T a = irradiance_to_T(rgb_a.rgb, dir_a.xyz);
    T b = irradiance_to_T(rgb_b.rgb, dir_b.xyz);
    T acc = init_T();
    accumulate_T(acc, a, scale);
    accumulate_T(acc, b, 1.0);
    store(i, 0, a);
    store(i, 1, mix_T(a, b, s));
    store(i, 2, acc);
    store(i, 3, scaleT(acc, scale));
#else
    T acc = load(i, 2);
    outputs[3 * i + 0] = vec4(project_T_irradiance(acc, N), 0.0);
    outputs[3 * i + 1] = vec4(project_T_irradiance_quarter(acc, N), 0.0);
    outputs[3 * i + 2] = vec4(project_T_irradiance_hemisphere(acc, N, Ng), 0.0);
#endif
}
