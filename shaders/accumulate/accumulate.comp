#version 430
// Running mean of T over frames (--accumulate): the converged reference of the same
// renderer. Blending stored T linearly is the T operator (ALGORITHM.md section 2).
// The mean is over the frames whose (jittered) sample of the pixel hit a surface: a frame
// that saw the sky through it brings no T, and counting it as zero would dilute the
// surface's T at silhouettes (the resolve weights by coverage itself).
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#include "include/t_storage.glsl"
#include "include/signal_io.glsl"

uniform sampler2D in_v_I;
uniform sampler2D in_CoCg;
uniform sampler2D gb_position;
layout(rgba32f) uniform image2D mean_v_I;
#if SIGNAL_HAS_COCG
layout(rg32f) uniform image2D mean_CoCg;
#endif
layout(r32f) uniform image2D mean_frames;  // frames in the mean so far
uniform bool u_first_frame;  // the mean starts over

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(pixel, imageSize(mean_v_I)))) return;
    float frames = u_first_frame ? 0.0 : imageLoad(mean_frames, pixel).x;
    T mean;
    if (texelFetch(gb_position, pixel, 0).w > 0.0) {
        T current = fetch_signal(in_v_I, in_CoCg, pixel);
#if SIGNAL_HAS_COCG
        T history = T(imageLoad(mean_v_I, pixel), imageLoad(mean_CoCg, pixel).xy);
#else
        T history = T(imageLoad(mean_v_I, pixel), vec2(0.0));
#endif
        frames += 1.0;
        mean = frames == 1.0 ? current : mix_T(history, current, 1.0 / frames);
    } else if (frames == 0.0) {
        mean = init_T();  // no surface yet
    } else {
        return;  // the mean so far stands
    }
    imageStore(mean_v_I, pixel, mean.v_I);
#if SIGNAL_HAS_COCG
    imageStore(mean_CoCg, pixel, vec4(mean.CoCg, 0.0, 0.0));
#endif
    imageStore(mean_frames, pixel, vec4(frames, 0.0, 0.0, 0.0));
}
