#version 430
// The viewer's display pass: one of the frame's textures, mapped for people (u_mode):
//  0 final (tonemapped beauty)   1-3 a signal as irradiance on the shading normal
//  4 albedo   5 shading normal   6 geometric normal   7 the T direction v/Y as a colour
//  8 the ambient fraction (Y - |v|) / Y   9 variance   10 history length   11 motion
#include "include/signal.glsl"
#include "include/tonemap.glsl"

in vec2 v_uv;
out vec4 out_color;

layout(binding = 0) uniform sampler2D u_source;       // beauty, signal v_I, or a G-buffer
layout(binding = 1) uniform sampler2D u_source_CoCg;  // the signal's CoCg
layout(binding = 2) uniform sampler2D u_normal_shading;
layout(binding = 3) uniform sampler2D u_normal_geometric;
uniform int u_mode;
uniform float u_inverse_exposure;
uniform float u_scale;  // a view's own scale (variance, motion)

void main() {
    ivec2 pixel = ivec2(v_uv * vec2(textureSize(u_source, 0)));
    pixel = min(pixel, textureSize(u_source, 0) - 1);
    vec4 texel = texelFetch(u_source, pixel, 0);
    vec3 colour;
    if (u_mode == 0) {
        colour = linear_to_srgb(aces_filmic(texel.rgb));
    } else if (u_mode <= 3) {
        T s = T(texel, texelFetch(u_source_CoCg, pixel, 0).xy);
        vec3 ns = texelFetch(u_normal_shading, pixel, 0).xyz;
        vec3 ng = texelFetch(u_normal_geometric, pixel, 0).xyz;
        colour = linear_to_srgb(aces_filmic(signal_irradiance(s, ns, ng) * u_inverse_exposure
                                            * u_scale));
    } else if (u_mode == 4) {
        colour = linear_to_srgb(clamp(texel.rgb, 0.0, 1.0));
    } else if (u_mode <= 6) {
        colour = texel.xyz * 0.5 + 0.5;
    } else if (u_mode == 7) {
        colour = texel.w > 0.0 ? texel.xyz / texel.w * 0.5 + 0.5 : vec3(0.0);
    } else if (u_mode == 8) {
        float ambient = texel.w > 0.0 ? (texel.w - min(length(texel.xyz), texel.w)) / texel.w
                                      : 0.0;
        colour = vec3(ambient);
    } else if (u_mode == 9) {
        colour = vec3(sqrt(max(texel.x, 0.0)) * u_scale);
    } else if (u_mode == 10) {
        colour = vec3(texel.x / 64.0);
    } else {
        colour = vec3(texel.xy * u_scale + 0.5, 0.5);
    }
    out_color = vec4(colour, 1.0);
}
