#version 430
// Running mean of T over frames (--accumulate): the converged reference of the same
// renderer. Blending stored T linearly is the T operator (ALGORITHM.md section 2).
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#include "include/t_storage.glsl"
#include "include/signal_io.glsl"

uniform sampler2D in_v_I;
uniform sampler2D in_CoCg;
layout(rgba32f) uniform image2D mean_v_I;
#if SIGNAL_HAS_COCG
layout(rg32f) uniform image2D mean_CoCg;
#endif
uniform float u_weight;  // 1 / frames so far

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(pixel, imageSize(mean_v_I)))) return;
    T current = fetch_signal(in_v_I, in_CoCg, pixel);
#if SIGNAL_HAS_COCG
    T history = T(imageLoad(mean_v_I, pixel), imageLoad(mean_CoCg, pixel).xy);
#else
    T history = T(imageLoad(mean_v_I, pixel), vec2(0.0));
#endif
    T mean = mix_T(history, current, u_weight);
    imageStore(mean_v_I, pixel, mean.v_I);
#if SIGNAL_HAS_COCG
    imageStore(mean_CoCg, pixel, vec4(mean.CoCg, 0.0, 0.0));
#endif
}
