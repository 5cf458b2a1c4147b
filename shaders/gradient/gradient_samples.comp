#version 430
// A-SVGF temporal gradient samples (Schied, Peters, Dachsbacher, HPG 2018), one per
// GRADIENT_STRATUM^2 stratum, on the stratum grid (the top-left ceil(size / STRATUM) texels).
// The lighting pass shaded one pixel p of the stratum with the random numbers that the
// pixel q it reprojects to used last frame (lighting.comp, GRADIENT_SAMPLES); here the
// gradient sample is |luma(re-shaded) - luma(q's samples last frame)|, kept only where q saw
// the same mesh and had used its own random numbers (was not itself a gradient pixel). Out: (|delta|, max(luma now, luma before), 1, 0), or 0 where the stratum has
// no sample (first frame, off screen, disoccluded, no surface).
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;

uniform sampler2D gradient_luma;          // this frame's (lighting.comp)
uniform sampler2D gradient_luma_history;  // last frame's
uniform sampler2D gb_motion;
uniform sampler2D gb_position;
uniform bool u_reset;
layout(rgba32f) writeonly uniform image2D out_gradient;

void main() {
    ivec2 stratum = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = textureSize(gb_position, 0);
    if (any(greaterThanEqual(stratum * GRADIENT_STRATUM, size))) return;
    vec4 result = vec4(0.0);
    for (int i = 0; i < GRADIENT_STRATUM * GRADIENT_STRATUM && !u_reset; ++i) {
        ivec2 pixel = stratum * GRADIENT_STRATUM + ivec2(i % GRADIENT_STRATUM,
                                                         i / GRADIENT_STRATUM);
        if (any(greaterThanEqual(pixel, size))) continue;
        vec4 now = texelFetch(gradient_luma, pixel, 0);
        if (now.y < 0.0) continue;  // not the stratum's gradient pixel
        ivec2 previous = ivec2(floor(vec2(pixel) + 0.5 + texelFetch(gb_motion, pixel, 0).xy));
        vec4 before = texelFetch(gradient_luma_history, previous, 0);
        float mesh = texelFetch(gb_position, pixel, 0).w;
        if (mesh > 0.0 && before.z == mesh && before.w == 0.0)
            result = vec4(abs(now.y - before.x), max(now.y, before.x), 1.0, 0.0);
        break;
    }
    imageStore(out_gradient, stratum, result);
}
