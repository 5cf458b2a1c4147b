#version 430
// Running mean of T over frames (--accumulate): the converged reference of the same
// renderer. Blending stored T linearly is the T operator (ALGORITHM.md section 2).
layout(local_size_x = 8, local_size_y = 8) in;
#include "include/t_storage.glsl"

layout(binding = 0) uniform sampler2D in_v_I;
layout(binding = 1) uniform sampler2D in_CoCg;
layout(binding = 0, rgba32f) uniform image2D mean_v_I;
layout(binding = 1, rg32f) uniform image2D mean_CoCg;
uniform float u_weight;  // 1 / frames so far

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(pixel, imageSize(mean_v_I)))) return;
    T current = T(texelFetch(in_v_I, pixel, 0), texelFetch(in_CoCg, pixel, 0).xy);
    T history = T(imageLoad(mean_v_I, pixel), imageLoad(mean_CoCg, pixel).xy);
    T mean = mix_T(history, current, u_weight);
    imageStore(mean_v_I, pixel, mean.v_I);
    imageStore(mean_CoCg, pixel, vec4(mean.CoCg, 0.0, 0.0));
}
