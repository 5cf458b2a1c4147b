#version 430
// The viewer's display pass: one of the frame's textures, mapped for people. DISPLAY_MODE
// (names from app/shared.py; app/viewer/display.py VIEWS say which texture each view shows):
//  FINAL tonemapped beauty   SIGNAL a signal as irradiance on the shading normal
//  ALBEDO   NORMAL a normal as a colour   DIRECTION the T direction v/Y as a colour
//  AMBIENT_FRACTION (Y - |v|) / Y   VARIANCE   HISTORY_LENGTH   MOTION
#include "include/signal_io.glsl"
#include "include/tonemap.glsl"
#include "include/octahedral.glsl"
#include "include/t_storage.glsl"
#include "include/moments.glsl"

in vec2 v_uv;
out vec4 out_color;

uniform sampler2D u_source;       // beauty, signal v_I, or a G-buffer target
#if DISPLAY_MODE == DISPLAY_MODE_SIGNAL
uniform sampler2D u_source_CoCg;  // the signal's CoCg
uniform sampler2D u_normal_shading;
uniform sampler2D u_normal_geometric;
uniform float u_inverse_exposure;
#endif
uniform float u_scale;  // a view's own scale (variance, motion)

void main() {
    ivec2 pixel = ivec2(v_uv * vec2(textureSize(u_source, 0)));
    pixel = min(pixel, textureSize(u_source, 0) - 1);
    vec4 texel = texelFetch(u_source, pixel, 0);
    vec3 colour;
#if DISPLAY_MODE == DISPLAY_MODE_FINAL
    colour = linear_to_srgb(aces_filmic(texel.rgb));
#elif DISPLAY_MODE == DISPLAY_MODE_SIGNAL
    T s = fetch_signal(u_source, u_source_CoCg, pixel);
    vec3 ns = fetch_normal(u_normal_shading, pixel);
    vec3 ng = fetch_normal(u_normal_geometric, pixel);
    colour = linear_to_srgb(aces_filmic(physical_irradiance(s, u_inverse_exposure, ns, ng)
                                        * u_scale));
#elif DISPLAY_MODE == DISPLAY_MODE_ALBEDO
    colour = linear_to_srgb(clamp(texel.rgb, 0.0, 1.0));
#elif DISPLAY_MODE == DISPLAY_MODE_NORMAL
    colour = fetch_normal(u_source, pixel) * 0.5 + 0.5;  // the G-buffer's octahedral texel
#elif DISPLAY_MODE == DISPLAY_MODE_DIRECTION
    colour = texel.w > 0.0 ? texel.xyz / texel.w * 0.5 + 0.5 : vec3(0.0);
#elif DISPLAY_MODE == DISPLAY_MODE_AMBIENT_FRACTION
    float ambient = texel.w > 0.0 ? (texel.w - min(length(texel.xyz), texel.w)) / texel.w : 0.0;
    colour = vec3(ambient);
#elif DISPLAY_MODE == DISPLAY_MODE_VARIANCE
    colour = vec3(sqrt(max(fetch_variance(u_source, pixel), 0.0)) * u_scale);
#elif DISPLAY_MODE == DISPLAY_MODE_HISTORY_LENGTH
    colour = vec3(texel.x / MAX_HISTORY);
#elif DISPLAY_MODE == DISPLAY_MODE_MOTION
    colour = vec3(texel.xy * u_scale + 0.5, 0.5);
#else
#error unknown DISPLAY_MODE (app/shared.py ENUMS names the values)
#endif
    out_color = vec4(colour, 1.0);
}
