// A-SVGF's per-pixel luma (app/passes/gradient.py): one scalar per pixel, written by the
// lighting pass (GRADIENT_SAMPLES), kept a frame as gradient_luma_history. Its magnitude is
// the luma of the pixel's samples this frame, at least 0; its sign bit is set where those
// samples used another pixel's random numbers (the stratum's gradient pixel, whose luma is
// then the re-shaded one). In the signal's precision: fp16's relative step 2^-11 moves
// alpha = GRADIENT_SCALE |delta| / max(luma) by under 0.01 (ASVGF_ALPHA_MIN is 1/64), and an
// unchanged light still gives delta = 0 exactly (both lumas round alike). The mesh a pixel
// saw is not stored here: the edges' mesh class is (include/edges.glsl).
#if T_PRECISION_FP32
#define GRADIENT_LUMA_FORMAT r32f
#else
#define GRADIENT_LUMA_FORMAT r16f
#endif

#ifdef T_STORAGE_MAX  // the writer (include/t_storage.glsl): within the storage's range
float gradient_luma_texel(float luma, bool reshaded) {
    float stored = clamp(luma, 0.0, T_STORAGE_MAX);
    return reshaded ? -stored : stored;  // -0.0 for a black gradient pixel: the sign counts
}
#endif

// Whether the pixel's samples used another pixel's random numbers (the sign bit).
bool gradient_luma_reshaded(float texel) { return floatBitsToUint(texel) >> 31 != 0u; }
