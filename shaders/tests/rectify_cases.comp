#version 430
// Test kernel for history rectification (tests/test_hard_cases.py): a history T clamped to
// the luma mean +- k sigma of 9 given neighbourhood lumas, as the temporal pass does
// (include/rectify.glsl), then written through the real storage format (row 0).
layout(local_size_x = 64) in;
#include "include/t_storage.glsl"
#include "include/signal.glsl"
#include "include/rectify.glsl"

// history v_I; (CoCg, k, -); 9 neighbourhood lumas in 3 vec4; the geometric normal
struct Item { vec4 v_I; vec4 CoCg_k; vec4 lumas[3]; vec4 Ng; };
layout(std430, binding = 0) readonly buffer Items { Item items[]; };
// per item: (history luma, low, high), (luma of the clamped T before storage, 0, 0)
layout(std430, binding = 1) writeonly buffer Out { vec4 bounds[]; };
layout(binding = 0, T_VI_FORMAT) writeonly uniform image2D stored_v_I;
layout(binding = 1, T_COCG_FORMAT) writeonly uniform image2D stored_CoCg;
uniform int count;

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= count) return;
    Item item = items[i];
    T history = T(item.v_I, item.CoCg_k.xy);
    float k = item.CoCg_k.z;
    float sum = 0.0, squares = 0.0;
    for (int j = 0; j < 9; ++j) {
        float l = item.lumas[j / 4][j % 4];
        sum += l;
        squares += l * l;
    }
    float mean = sum / 9.0;
    float sigma = sqrt(max(squares / 9.0 - mean * mean, 0.0));
    float luma = signal_luma(history, item.Ng.xyz);
    T clamped = clamp_signal_luma(history, luma, mean - k * sigma, mean + k * sigma);
    bounds[2 * i] = vec4(luma, mean - k * sigma, mean + k * sigma, 0.0);
    bounds[2 * i + 1] = vec4(signal_luma(clamped, item.Ng.xyz), 0.0, 0.0, 0.0);
    T stored = storable_T(clamped);
    imageStore(stored_v_I, ivec2(i, 0), stored.v_I);
    imageStore(stored_CoCg, ivec2(i, 0), vec4(stored.CoCg, 0.0, 0.0));
}
