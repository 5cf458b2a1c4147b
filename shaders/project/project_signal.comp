#version 430
// Projection pass, run on demand when the EXR is written, not every frame: one stored
// signal (T_noisy, T_temporal, the denoised signal) as irradiance on the shading normal,
// by the same signal_irradiance the resolve applies (include/signal.glsl, per ENCODING
// and PROJECTION). The EXR's per-stage layers come from here.
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#include "include/signal_io.glsl"
#include "include/octahedral.glsl"

uniform sampler2D in_v_I;
uniform sampler2D in_CoCg;
uniform sampler2D gb_normal_geometric;
uniform sampler2D gb_normal_shading;
layout(rgba32f) writeonly uniform image2D out_irradiance;

uniform float u_inverse_exposure;

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(pixel, imageSize(out_irradiance)))) return;
    // Projected as the resolve does: in physical units (physical_irradiance).
    T signal = fetch_signal(in_v_I, in_CoCg, pixel);
    vec3 ns = fetch_normal(gb_normal_shading, pixel);
    vec3 ng = fetch_normal(gb_normal_geometric, pixel);
    vec3 irradiance = physical_irradiance(signal, u_inverse_exposure, ns, ng);
    imageStore(out_irradiance, pixel, vec4(irradiance, 1.0));
}
