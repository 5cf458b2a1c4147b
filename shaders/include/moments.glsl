// The temporal moments of the luminance (SVGF section 4.1: E[l], E[l^2]) as stored: the
// mean and the standard deviation, in the signal's precision (T_COCG_FORMAT: rg16f for an
// fp16 signal). E[l^2] itself overflows fp16 for l > 256, and E[l^2] - E[l]^2 of two fp16
// values cancels to nothing where the variance is small next to the mean; the standard
// deviation keeps fp16's relative precision at any ratio. The readers blend and filter
// (E[l], E[l^2]) as before: fetch_moments gives them back. app/packing.py mirrors it.
// Included after include/t_storage.glsl.

vec2 fetch_moments(sampler2D moments, ivec2 q) {
    vec2 stored = texelFetch(moments, q, 0).xy;
    return vec2(stored.x, stored.y * stored.y + stored.x * stored.x);
}

// The variance, E[l^2] - E[l]^2, without the cancellation.
float fetch_moments_variance(sampler2D moments, ivec2 q) {
    float deviation = texelFetch(moments, q, 0).y;
    return deviation * deviation;
}

// (E[l], E[l^2]) -> the texel (a negative variance from rounding is 0), within the storage's
// range (include/t_storage.glsl: fp16's, below its largest value).
vec4 moments_texel(vec2 m) {
    float deviation = sqrt(max(m.y - m.x * m.x, 0.0));
    return vec4(clamp(m.x, -T_STORAGE_MAX, T_STORAGE_MAX), min(deviation, T_STORAGE_MAX), 0.0,
                0.0);
}

// The denoiser's per-pixel scalars (history length, variance) in the signal's precision:
// r16f for an fp16 signal, where the variance is stored as its fourth root; r32f holds the
// variance as is. The variance itself overflows fp16 above a deviation of 256, and the
// deviation underflows it: each a-trous step divides a pixel's variance by about the sum of
// its squared weights, so after a few steps a dark pixel's deviation falls below fp16's
// smallest normal (6.1e-5) and reads 0, which turns its luminance stop's bound off and lets
// bright neighbours in (the helmet: the lighting relMSE 1.48x from 1 to 5 steps at 128x128,
// 1.02x with the fourth root; docs/denoiser.md "Stop 22"). The fourth root stays normal down
// to a variance of 1.4e-17, with the variance within 4 x 2^-10 relative. Every reader of a
// variance texture goes through fetch_variance; app/packing.py decode_variance mirrors it.
#if T_PRECISION_FP32
#define SCALAR_FORMAT r32f
#else
#define SCALAR_FORMAT r16f
#endif

float fetch_variance(sampler2D variance, ivec2 q) {
    float stored = texelFetch(variance, q, 0).x;
#if T_PRECISION_FP32
    return stored;
#else
    float squared = stored * stored;
    return squared * squared;
#endif
}

vec4 variance_texel(float variance) {
#if T_PRECISION_FP32
    return vec4(variance);
#else
    return vec4(min(sqrt(sqrt(max(variance, 0.0))), T_STORAGE_MAX));
#endif
}
