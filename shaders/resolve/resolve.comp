#version 430
// Resolve pass: project the lighting signal onto the shading normal (ALGORITHM.md
// section 2, step 4; signal_irradiance per ENCODING), Lambert:
// radiance = albedo / pi * irradiance + emission. Sky pixels show the sky.
// RUNNING_MEAN (--accumulate): the outputs hold the mean of every frame's result so far,
// each frame projected on its own (jittered) G-buffer, so that the mean is each pixel's
// box-filtered average; the irradiance is written only then (otherwise it is the signal's
// projection, which the renderer computes on demand: app/renderer.py irradiance).
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#include "include/t_storage.glsl"
#include "include/signal_io.glsl"
#include "include/octahedral.glsl"
#include "include/float_rounding.glsl"
#if HAS_SKY
#include "include/sky.glsl"
#endif

// Inputs are read through texture units (texelFetch), outputs through image units:
// GL 4.3 guarantees only 8 image units to a compute shader.
uniform sampler2D in_v_I;
uniform sampler2D in_CoCg;
uniform sampler2D gb_position;
uniform sampler2D gb_normal_geometric;
uniform sampler2D gb_normal_shading;
uniform sampler2D gb_albedo;
uniform sampler2D gb_emission;
#if RUNNING_MEAN
layout(rgba32f) uniform image2D out_beauty;
layout(rgba32f) uniform image2D out_irradiance;
uniform float u_weight;  // 1 / frames so far
#else
layout(T_VI_FORMAT) writeonly uniform image2D out_beauty;  // the signal's precision
#endif

uniform float u_inverse_exposure;
uniform mat4 u_inverse_view_projection;

const float INV_PI = 0.318309886183791;


void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = imageSize(out_beauty);
    if (any(greaterThanEqual(pixel, size))) return;
    vec4 position = texelFetch(gb_position, pixel, 0);
    vec3 beauty = vec3(0.0), irradiance = vec3(0.0);
    if (position.w > 0.0) {
#if STOCHASTIC
        T lighting = fetch_signal(in_v_I, in_CoCg, pixel);
        vec3 ns = fetch_normal(gb_normal_shading, pixel);
        vec3 ng = fetch_normal(gb_normal_geometric, pixel);
        irradiance = physical_irradiance(lighting, u_inverse_exposure, ns, ng);
#endif
        beauty = texelFetch(gb_albedo, pixel, 0).rgb * INV_PI * irradiance
               + texelFetch(gb_emission, pixel, 0).rgb;
    } else {
#if HAS_SKY
        vec2 ndc = (vec2(pixel) + 0.5) / vec2(size) * 2.0 - 1.0;
        vec4 far_point = u_inverse_view_projection * vec4(ndc, 1.0, 1.0);
        vec4 near_point = u_inverse_view_projection * vec4(ndc, -1.0, 1.0);
        beauty = sky_radiance(normalize(far_point.xyz / far_point.w - near_point.xyz / near_point.w));
#endif
    }
#if RUNNING_MEAN
    if (u_weight < 1.0) {  // the first frame replaces whatever the textures held
        beauty = mix(imageLoad(out_beauty, pixel).rgb, beauty, u_weight);
        irradiance = mix(imageLoad(out_irradiance, pixel).rgb, irradiance, u_weight);
    }
#elif !T_PRECISION_FP32
    // fp16's largest (a sun is not inf), rounded as include/float_rounding.glsl says
    beauty = nearest_float(min(beauty, vec3(FP16_MAX)), ivec3(10), ivec3(-24));
#endif
    imageStore(out_beauty, pixel, vec4(beauty, 1.0));
#if RUNNING_MEAN
    imageStore(out_irradiance, pixel, vec4(irradiance, 1.0));
#endif
}
