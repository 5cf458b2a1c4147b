#version 430
// A-SVGF temporal gradient samples (Schied, Peters, Dachsbacher, HPG 2018), one per
// GRADIENT_STRATUM^2 stratum, into the stratum grid's texture. The lighting pass shaded one
// pixel p of the stratum with the random numbers that the pixel q it reprojects to used
// last frame (lighting.comp, GRADIENT_SAMPLES); here the gradient sample is
// |luma(re-shaded) - luma(q's samples last frame)|, kept only where q saw the same mesh
// (by the edges' mesh class, include/edges.glsl: meshes 253 ids apart pass too, as in the
// reprojection) and had used its own random numbers (was not itself a gradient pixel).
// Out: (|delta|, max(luma now, luma before), delta = now - before, luma before), or
// (0, -1, 0, 0) where the stratum has no sample (first frame, off screen, disoccluded, no
// surface).
#include "include/edges.glsl"
#include "include/gradient_luma.glsl"
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;

uniform sampler2D gradient_luma;          // this frame's (lighting.comp)
uniform sampler2D gradient_luma_history;  // last frame's
uniform sampler2D previous_edges;         // last frame's mesh classes (temporal pass)
uniform sampler2D gb_motion;
uniform sampler2D gb_position;
uniform bool u_reset;
layout(rgba16f) writeonly uniform image2D out_gradient;

void main() {
    ivec2 stratum = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = textureSize(gb_position, 0);
    if (any(greaterThanEqual(stratum * GRADIENT_STRATUM, size))) return;
    vec4 result = vec4(0.0, -1.0, 0.0, 0.0);
    for (int i = 0; i < GRADIENT_STRATUM * GRADIENT_STRATUM && !u_reset; ++i) {
        ivec2 pixel = stratum * GRADIENT_STRATUM + ivec2(i % GRADIENT_STRATUM,
                                                         i / GRADIENT_STRATUM);
        if (any(greaterThanEqual(pixel, size))) continue;
        float now = texelFetch(gradient_luma, pixel, 0).x;
        if (!gradient_luma_reshaded(now)) continue;  // not the stratum's gradient pixel
        ivec2 previous = ivec2(floor(vec2(pixel) + 0.5 + texelFetch(gb_motion, pixel, 0).xy));
        float before = texelFetch(gradient_luma_history, previous, 0).x;
        float mesh = edge_mesh(texelFetch(gb_position, pixel, 0).w);
        if (mesh > 0.0 && fetch_edge(previous_edges, previous).mesh == mesh
            && !gradient_luma_reshaded(before))
            result = vec4(abs(-now - before), max(-now, before), -now - before, before);
        break;
    }
    imageStore(out_gradient, stratum, result);
}
