#version 430
// G-buffer raster pass. Geometric normals come from screen-space derivatives of the world
// position (exact for flat triangles), flipped to face the camera: geometry is two-sided.
// NORMAL_MAP: none, procedural bumps or a tangent-space texture. ALBEDO_TEXTURE: 0/1.
// ALPHA_MASK (with ALBEDO_TEXTURE): glTF alphaMode MASK, texels whose alpha is below
// u_alpha_cutoff are holes (app/gltf.py). EMISSION_TEXTURE: 0/1, an sRGB texture
// multiplying u_emission.
#include "include/color.glsl"
#include "include/octahedral.glsl"
#include "include/float_rounding.glsl"
#include "include/edges.glsl"

in vec3 v_world;
in vec3 v_object;
in vec3 v_normal;
in vec2 v_uv;
in float v_view_depth;
#if MOTION_VECTORS
in vec4 v_previous_clip;
in vec4 v_clip;
#endif

uniform vec3 u_camera_position;
uniform vec3 u_albedo;
uniform vec3 u_emission;
uniform bool u_one_sided_emitter;
uniform float u_mesh_id;
uniform vec2 u_viewport;
#if ALBEDO_TEXTURE
uniform sampler2D u_albedo_texture;
#endif
#if ALPHA_MASK
uniform float u_alpha_cutoff;
#endif
#if EMISSION_TEXTURE
uniform sampler2D u_emission_texture;
#endif
#if NORMAL_MAP != NORMAL_MAP_NONE
uniform float u_normal_strength;
uniform float u_bump_frequency;
uniform mat3 u_normal_matrix;  // also in the vertex stage
#endif
#if NORMAL_MAP == NORMAL_MAP_TEXTURE
uniform sampler2D u_normal_texture;
#endif

layout(location = 0) out vec4 out_position;        // world xyz, w = mesh id + 1 (0 = sky)
layout(location = 1) out vec2 out_normal_geometric;  // octahedral (normal_texel)
layout(location = 2) out vec2 out_normal_shading;
layout(location = 3) out vec4 out_albedo;
layout(location = 4) out vec3 out_emission;       // r11f_g11f_b10f
layout(location = 5) out vec4 out_edges;          // include/edges.glsl: view depth, normal, mesh
layout(location = 6) out float out_depth_derivative;  // of the view depth, in screen space
layout(location = 7) out vec2 out_motion;          // pixels from here to the previous frame

// Egg-crate height field h = cos(kx) + cos(ky) + cos(kz) in object space, so bumps stick to
// moving objects; its gradient tilts the normal.
vec3 bump_normal(vec3 n) {
#if NORMAL_MAP == NORMAL_MAP_BUMPS
    float k = 6.28318530718 * u_bump_frequency;
    vec3 gradient = u_normal_matrix * (-sin(k * v_object));
    vec3 tangential = gradient - dot(gradient, n) * n;
    return normalize(n - u_normal_strength * tangential);
#elif NORMAL_MAP == NORMAL_MAP_TEXTURE
    // Cotangent frame from derivatives: no precomputed tangents needed.
    vec3 dp1 = dFdx(v_world), dp2 = dFdy(v_world);
    vec2 duv1 = dFdx(v_uv), duv2 = dFdy(v_uv);
    vec3 dp2perp = cross(dp2, n), dp1perp = cross(n, dp1);
    vec3 t = dp2perp * duv1.x + dp1perp * duv2.x;
    vec3 b = dp2perp * duv1.y + dp1perp * duv2.y;
    float invmax = inversesqrt(max(max(dot(t, t), dot(b, b)), 1e-30));
    vec3 m = texture(u_normal_texture, v_uv).xyz * 2.0 - 1.0;
    m.xy *= u_normal_strength;
    vec3 perturbed = mat3(t * invmax, b * invmax, n) * m;
    return dot(perturbed, perturbed) > 1e-12 ? normalize(perturbed) : n;
#elif NORMAL_MAP == NORMAL_MAP_NONE
    return n;
#else
#error unknown NORMAL_MAP (app/shared.py ENUMS names the values)
#endif
}

void main() {
    vec3 to_camera = u_camera_position - v_world;
    vec3 ng = cross(dFdx(v_world), dFdy(v_world));
    // Degenerate (zero-area) fragments fall back to the interpolated normal.
    ng = dot(ng, ng) > 0.0 ? normalize(ng) : normalize(v_normal + vec3(0.0, 1e-20, 0.0));
    bool front = dot(ng, to_camera) >= 0.0;
    ng = front ? ng : -ng;
    vec3 ns = dot(v_normal, v_normal) > 0.0 ? normalize(v_normal) : ng;
    ns = dot(ns, ng) >= 0.0 ? ns : -ns;
    ns = bump_normal(ns);

    vec3 albedo = u_albedo;
#if ALBEDO_TEXTURE
    vec4 texel = texture(u_albedo_texture, v_uv);
    albedo *= srgb_to_linear(texel.rgb);
#endif
#if ALPHA_MASK
    // After every derivative above: they need this fragment's neighbours in the quad.
    if (texel.a < u_alpha_cutoff) discard;
#endif
    bool emits = !u_one_sided_emitter || gl_FrontFacing;
    vec3 emission = u_emission;
#if EMISSION_TEXTURE
    emission *= srgb_to_linear(texture(u_emission_texture, v_uv).rgb);
#endif

    out_position = vec4(v_world, u_mesh_id + 1.0);
    out_normal_geometric = normal_texel(ng);
    out_normal_shading = normal_texel(ns);
    // The albedo target is 10-bit unorm (app/passes/gbuffer.py): rounded here to the level
    // plus a quarter, so that a driver that truncates (llvmpipe) stores the nearest level.
    out_albedo = vec4((roundEven(clamp(albedo, 0.0, 1.0) * 1023.0) + 0.25) / 1023.0, 1.0);
    // Rounded to the target's nearest (include/float_rounding.glsl), within its range.
    vec3 stored = min(emits ? max(emission, 0.0) : vec3(0.0), vec3(65024.0, 65024.0, 64512.0));
    out_emission = nearest_float(stored, ivec3(6, 6, 5), ivec3(-20, -20, -19));
    out_edges = pack_edge(v_view_depth, ng, u_mesh_id + 1.0);
    // r16f: rounded to the nearest half as the emission (a truncating driver would store
    // the value below), within its range.
    float derivative = max(abs(dFdx(v_view_depth)), abs(dFdy(v_view_depth)));
    out_depth_derivative = nearest_float(vec3(min(derivative, FP16_MAX)), ivec3(10),
                                         ivec3(-24)).x;
#if MOTION_VECTORS
    vec2 ndc = v_clip.xy / v_clip.w;
    vec2 previous_ndc = v_previous_clip.xy / v_previous_clip.w;
    out_motion = (previous_ndc - ndc) * 0.5 * u_viewport;
#else
    out_motion = vec2(0.0);
#endif
}
